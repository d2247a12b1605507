% Simscape(TM) Multibody(TM) version: 7.2

% Hand-written test data for eqcheck: a two-joint arm on a massless reference ground part (no material),
% a massless marker part welded to link 1, and a plate with a screw that float on a six-DoF joint
% (SixDofRigidTransform: nothing in the CAD assembly constrains them).

%%%VariableName:smiData


%============= RigidTransform =============%

%Initialize the RigidTransform structure array by filling in null values.
smiData.RigidTransform(12).translation = [0.0 0.0 0.0];
smiData.RigidTransform(12).angle = 0.0;
smiData.RigidTransform(12).axis = [0.0 0.0 0.0];
smiData.RigidTransform(12).ID = '';

%Translation Method - Cartesian
%Rotation Method - Arbitrary Axis
smiData.RigidTransform(1).translation = [0 0 0];  % mm
smiData.RigidTransform(1).angle = 0;  % rad
smiData.RigidTransform(1).axis = [0 0 0];
smiData.RigidTransform(1).ID = 'B[Ground-1:-:Base-1]';

smiData.RigidTransform(2).translation = [0 0 0];  % mm
smiData.RigidTransform(2).angle = 0;  % rad
smiData.RigidTransform(2).axis = [0 0 0];
smiData.RigidTransform(2).ID = 'F[Ground-1:-:Base-1]';

smiData.RigidTransform(3).translation = [0 0 50];  % mm
smiData.RigidTransform(3).angle = 0;  % rad
smiData.RigidTransform(3).axis = [0 0 0];
smiData.RigidTransform(3).ID = 'B[Base-1:-:Link-1]';

smiData.RigidTransform(4).translation = [0 0 0];  % mm
smiData.RigidTransform(4).angle = 0;  % rad
smiData.RigidTransform(4).axis = [0 0 0];
smiData.RigidTransform(4).ID = 'F[Base-1:-:Link-1]';

smiData.RigidTransform(5).translation = [200 0 0];  % mm
smiData.RigidTransform(5).angle = 0;  % rad
smiData.RigidTransform(5).axis = [0 0 0];
smiData.RigidTransform(5).ID = 'B[Link-1:-:Marker-1]';

smiData.RigidTransform(6).translation = [0 0 0];  % mm
smiData.RigidTransform(6).angle = 0;  % rad
smiData.RigidTransform(6).axis = [0 0 0];
smiData.RigidTransform(6).ID = 'F[Link-1:-:Marker-1]';

smiData.RigidTransform(7).translation = [300 0 0];  % mm
smiData.RigidTransform(7).angle = 1.5707963267948966;  % rad
smiData.RigidTransform(7).axis = [1 0 0];
smiData.RigidTransform(7).ID = 'B[Link-1:-:Link2-1]';

smiData.RigidTransform(8).translation = [0 0 0];  % mm
smiData.RigidTransform(8).angle = 0;  % rad
smiData.RigidTransform(8).axis = [0 0 0];
smiData.RigidTransform(8).ID = 'F[Link-1:-:Link2-1]';

smiData.RigidTransform(9).translation = [10 0 0];  % mm
smiData.RigidTransform(9).angle = 0;  % rad
smiData.RigidTransform(9).axis = [0 0 0];
smiData.RigidTransform(9).ID = 'B[Plate-1:-:Screw-1]';

smiData.RigidTransform(10).translation = [0 0 0];  % mm
smiData.RigidTransform(10).angle = 0;  % rad
smiData.RigidTransform(10).axis = [0 0 0];
smiData.RigidTransform(10).ID = 'F[Plate-1:-:Screw-1]';

smiData.RigidTransform(11).translation = [0 0 0];  % mm
smiData.RigidTransform(11).angle = 0;  % rad
smiData.RigidTransform(11).axis = [0 0 0];
smiData.RigidTransform(11).ID = 'RootGround[Ground-1]';

smiData.RigidTransform(12).translation = [500 500 0];  % mm
smiData.RigidTransform(12).angle = 0.3;  % rad
smiData.RigidTransform(12).axis = [0 0 1];
smiData.RigidTransform(12).ID = 'SixDofRigidTransform[Plate-1]';


%============= Solid =============%

%Initialize the Solid structure array by filling in null values.
smiData.Solid(7).mass = 0.0;
smiData.Solid(7).CoM = [0.0 0.0 0.0];
smiData.Solid(7).MoI = [0.0 0.0 0.0];
smiData.Solid(7).PoI = [0.0 0.0 0.0];
smiData.Solid(7).color = [0.0 0.0 0.0];
smiData.Solid(7).opacity = 0.0;
smiData.Solid(7).ID = '';

%Inertia Type - Custom
%Visual Properties - Simple
smiData.Solid(1).mass = 0;  % kg
smiData.Solid(1).CoM = [0 0 0];  % mm
smiData.Solid(1).MoI = [0 0 0];  % kg*mm^2
smiData.Solid(1).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(1).color = [0.5 0.5 0.5];
smiData.Solid(1).opacity = 1;
smiData.Solid(1).ID = 'Ground*:*Default';

smiData.Solid(2).mass = 2;  % kg
smiData.Solid(2).CoM = [0 0 20];  % mm
smiData.Solid(2).MoI = [4000 4000 2000];  % kg*mm^2
smiData.Solid(2).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(2).color = [0.5 0.5 0.5];
smiData.Solid(2).opacity = 1;
smiData.Solid(2).ID = 'Base*:*Default';

smiData.Solid(3).mass = 1;  % kg
smiData.Solid(3).CoM = [150 0 0];  % mm
smiData.Solid(3).MoI = [500 8000 8000];  % kg*mm^2
smiData.Solid(3).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(3).color = [0.5 0.5 0.5];
smiData.Solid(3).opacity = 1;
smiData.Solid(3).ID = 'Link*:*Default';

smiData.Solid(4).mass = 0;  % kg
smiData.Solid(4).CoM = [0 0 0];  % mm
smiData.Solid(4).MoI = [0 0 0];  % kg*mm^2
smiData.Solid(4).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(4).color = [0.5 0.5 0.5];
smiData.Solid(4).opacity = 1;
smiData.Solid(4).ID = 'Marker*:*Default';

smiData.Solid(5).mass = 0.5;  % kg
smiData.Solid(5).CoM = [120 0 5];  % mm
smiData.Solid(5).MoI = [300 3000 3000];  % kg*mm^2
smiData.Solid(5).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(5).color = [0.5 0.5 0.5];
smiData.Solid(5).opacity = 1;
smiData.Solid(5).ID = 'Link2*:*Default';

smiData.Solid(6).mass = 0.5;  % kg
smiData.Solid(6).CoM = [0 0 2];  % mm
smiData.Solid(6).MoI = [1000 1000 2000];  % kg*mm^2
smiData.Solid(6).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(6).color = [0.5 0.5 0.5];
smiData.Solid(6).opacity = 1;
smiData.Solid(6).ID = 'Plate*:*Default';

smiData.Solid(7).mass = 0.01;  % kg
smiData.Solid(7).CoM = [0 0 5];  % mm
smiData.Solid(7).MoI = [1 1 0.5];  % kg*mm^2
smiData.Solid(7).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(7).color = [0.5 0.5 0.5];
smiData.Solid(7).opacity = 1;
smiData.Solid(7).ID = 'Screw*:*Default';


%============= Joint =============%

%Initialize the RevoluteJoint structure array by filling in null values.
smiData.RevoluteJoint(2).Rz.Pos = 0.0;
smiData.RevoluteJoint(2).ID = '';

smiData.RevoluteJoint(1).Rz.Pos = 30;  % deg
smiData.RevoluteJoint(1).ID = '[Base-1:-:Link-1]';

smiData.RevoluteJoint(2).Rz.Pos = -45;  % deg
smiData.RevoluteJoint(2).ID = '[Link-1:-:Link2-1]';
