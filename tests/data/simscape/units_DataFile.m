% Simscape(TM) Multibody(TM) version: 7.2

% Hand-written test data for eqcheck: every unit the exporter writes, mixed line by line.
% Base in mm/kg/kg*mm^2, Arm in cm/g/g*cm^2, Forearm in in/lbm/lbm*in^2, Hand in m/kg/kg*m^2 with PoI in g*mm^2.

%%%VariableName:smiData


%============= RigidTransform =============%

%Initialize the RigidTransform structure array by filling in null values.
smiData.RigidTransform(7).translation = [0.0 0.0 0.0];
smiData.RigidTransform(7).angle = 0.0;
smiData.RigidTransform(7).axis = [0.0 0.0 0.0];
smiData.RigidTransform(7).ID = '';

%Translation Method - Cartesian
%Rotation Method - Arbitrary Axis
smiData.RigidTransform(1).translation = [0 0 10];  % cm
smiData.RigidTransform(1).angle = 0;  % deg
smiData.RigidTransform(1).axis = [0 0 0];
smiData.RigidTransform(1).ID = 'B[Base-1:-:Arm-1]';

smiData.RigidTransform(2).translation = [0 0 0];  % in
smiData.RigidTransform(2).angle = 0;  % rad
smiData.RigidTransform(2).axis = [0 0 0];
smiData.RigidTransform(2).ID = 'F[Base-1:-:Arm-1]';

smiData.RigidTransform(3).translation = [500 0 0];  % mm
smiData.RigidTransform(3).angle = 90;  % deg
smiData.RigidTransform(3).axis = [1 0 0];
smiData.RigidTransform(3).ID = 'B[Arm-1:-:Forearm-1]';

smiData.RigidTransform(4).translation = [-2 0 0];  % cm
smiData.RigidTransform(4).angle = 90;  % deg
smiData.RigidTransform(4).axis = [1 0 0];
smiData.RigidTransform(4).ID = 'F[Arm-1:-:Forearm-1]';

smiData.RigidTransform(5).translation = [12 0 0];  % in
smiData.RigidTransform(5).angle = 1.5707963267948966;  % rad
smiData.RigidTransform(5).axis = [0 1 0];
smiData.RigidTransform(5).ID = 'B[Forearm-1:-:Hand-1]';

smiData.RigidTransform(6).translation = [0 0 -0.01];  % m
smiData.RigidTransform(6).angle = 0;  % rad
smiData.RigidTransform(6).axis = [0 0 0];
smiData.RigidTransform(6).ID = 'F[Forearm-1:-:Hand-1]';

smiData.RigidTransform(7).translation = [0 0 0];  % m
smiData.RigidTransform(7).angle = 0;  % rad
smiData.RigidTransform(7).axis = [0 0 0];
smiData.RigidTransform(7).ID = 'RootGround[Base-1]';


%============= Solid =============%
%Center of Mass (CoM) %Moments of Inertia (MoI) %Product of Inertia (PoI)

%Initialize the Solid structure array by filling in null values.
smiData.Solid(4).mass = 0.0;
smiData.Solid(4).CoM = [0.0 0.0 0.0];
smiData.Solid(4).MoI = [0.0 0.0 0.0];
smiData.Solid(4).PoI = [0.0 0.0 0.0];
smiData.Solid(4).color = [0.0 0.0 0.0];
smiData.Solid(4).opacity = 0.0;
smiData.Solid(4).ID = '';

%Inertia Type - Custom
%Visual Properties - Simple
smiData.Solid(1).mass = 2;  % kg
smiData.Solid(1).CoM = [0 0 50];  % mm
smiData.Solid(1).MoI = [20000 20000 10000];  % kg*mm^2
smiData.Solid(1).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(1).color = [0.5 0.5 0.5];
smiData.Solid(1).opacity = 1;
smiData.Solid(1).ID = 'Base*:*Default';

smiData.Solid(2).mass = 500;  % g
smiData.Solid(2).CoM = [25 0 0];  % cm
smiData.Solid(2).MoI = [10000 20000 20000];  % g*cm^2
smiData.Solid(2).PoI = [0 0 0];  % g*cm^2
smiData.Solid(2).color = [0.5 0.5 0.5];
smiData.Solid(2).opacity = 1;
smiData.Solid(2).ID = 'Arm*:*Default';

smiData.Solid(3).mass = 1;  % lbm
smiData.Solid(3).CoM = [6 0 0];  % in
smiData.Solid(3).MoI = [1 3 3];  % lbm*in^2
smiData.Solid(3).PoI = [0 0 0];  % lbm*in^2
smiData.Solid(3).color = [0.5 0.5 0.5];
smiData.Solid(3).opacity = 1;
smiData.Solid(3).ID = 'Forearm*:*Default';

smiData.Solid(4).mass = 0.2;  % kg
smiData.Solid(4).CoM = [0 0 0.05];  % m
smiData.Solid(4).MoI = [0.0001 0.0001 0.0001];  % kg*m^2
smiData.Solid(4).PoI = [0 0 100];  % g*mm^2
smiData.Solid(4).color = [0.5 0.5 0.5];
smiData.Solid(4).opacity = 1;
smiData.Solid(4).ID = 'Hand*:*Default';


%============= Joint =============%

%Initialize the RevoluteJoint structure array by filling in null values.
smiData.RevoluteJoint(2).Rz.Pos = 0.0;
smiData.RevoluteJoint(2).ID = '';

smiData.RevoluteJoint(1).Rz.Pos = 30;  % deg
smiData.RevoluteJoint(1).ID = '[Base-1:-:Arm-1]';

smiData.RevoluteJoint(2).Rz.Pos = 0.5;  % rad
smiData.RevoluteJoint(2).ID = '[Arm-1:-:Forearm-1]';


%Initialize the PrismaticJoint structure array by filling in null values.
smiData.PrismaticJoint(1).Pz.Pos = 0.0;
smiData.PrismaticJoint(1).ID = '';

smiData.PrismaticJoint(1).Pz.Pos = 2;  % in
smiData.PrismaticJoint(1).ID = '[Forearm-1:-:Hand-1]';
