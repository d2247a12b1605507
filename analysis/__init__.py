"""What the mechanics *says*, independent of MuJoCo: kinematics, Jacobians, tau_eq, singularities, drift logs."""
