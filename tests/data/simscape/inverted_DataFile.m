% Simscape(TM) Multibody(TM) version: 7.2

% Hand-written test data for eqcheck: base/follower is not parent/child.
% The joint [Arm-1:-:Base-1] has the moving arm as its base and the grounded part as its follower
% (inverted), the weld [Tool-1:-:Arm-1] likewise; [Arm-1:-:Finger-1] is the usual way round.
% The ground is placed off the world origin and tilted.

%%%VariableName:smiData


%============= RigidTransform =============%

%Initialize the RigidTransform structure array by filling in null values.
smiData.RigidTransform(7).translation = [0.0 0.0 0.0];
smiData.RigidTransform(7).angle = 0.0;
smiData.RigidTransform(7).axis = [0.0 0.0 0.0];
smiData.RigidTransform(7).ID = '';

%Translation Method - Cartesian
%Rotation Method - Arbitrary Axis
smiData.RigidTransform(1).translation = [100 0 50];  % mm
smiData.RigidTransform(1).angle = 1.5707963267948966;  % rad
smiData.RigidTransform(1).axis = [1 0 0];
smiData.RigidTransform(1).ID = 'B[Arm-1:-:Base-1]';

smiData.RigidTransform(2).translation = [0 0 200];  % mm
smiData.RigidTransform(2).angle = 0.5;  % rad
smiData.RigidTransform(2).axis = [0 0.6 0.8];
smiData.RigidTransform(2).ID = 'F[Arm-1:-:Base-1]';

smiData.RigidTransform(3).translation = [30 -20 10];  % mm
smiData.RigidTransform(3).angle = 2.5;  % rad
smiData.RigidTransform(3).axis = [0.48 0.6 0.64];
smiData.RigidTransform(3).ID = 'B[Tool-1:-:Arm-1]';

smiData.RigidTransform(4).translation = [-300 0 0];  % mm
smiData.RigidTransform(4).angle = 0;  % rad
smiData.RigidTransform(4).axis = [0 0 0];
smiData.RigidTransform(4).ID = 'F[Tool-1:-:Arm-1]';

smiData.RigidTransform(5).translation = [250 10 0];  % mm
smiData.RigidTransform(5).angle = 0.9;  % rad
smiData.RigidTransform(5).axis = [0 1 0];
smiData.RigidTransform(5).ID = 'B[Arm-1:-:Finger-1]';

smiData.RigidTransform(6).translation = [0 0 15];  % mm
smiData.RigidTransform(6).angle = 3.0;  % rad
smiData.RigidTransform(6).axis = [0.8 0 0.6];
smiData.RigidTransform(6).ID = 'F[Arm-1:-:Finger-1]';

smiData.RigidTransform(7).translation = [10 20 30];  % mm
smiData.RigidTransform(7).angle = 0.3;  % rad
smiData.RigidTransform(7).axis = [1 0 0];
smiData.RigidTransform(7).ID = 'RootGround[Base-1]';


%============= Solid =============%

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
smiData.Solid(1).mass = 5;  % kg
smiData.Solid(1).CoM = [0 0 100];  % mm
smiData.Solid(1).MoI = [50000 50000 20000];  % kg*mm^2
smiData.Solid(1).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(1).color = [0.5 0.5 0.5];
smiData.Solid(1).opacity = 1;
smiData.Solid(1).ID = 'Base*:*Default';

smiData.Solid(2).mass = 1.5;  % kg
smiData.Solid(2).CoM = [150 0 0];  % mm
smiData.Solid(2).MoI = [1000 12000 12000];  % kg*mm^2
smiData.Solid(2).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(2).color = [0.5 0.5 0.5];
smiData.Solid(2).opacity = 1;
smiData.Solid(2).ID = 'Arm*:*Default';

smiData.Solid(3).mass = 0.4;  % kg
smiData.Solid(3).CoM = [10 5 0];  % mm
smiData.Solid(3).MoI = [300 400 500];  % kg*mm^2
smiData.Solid(3).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(3).color = [0.5 0.5 0.5];
smiData.Solid(3).opacity = 1;
smiData.Solid(3).ID = 'Tool*:*Default';

smiData.Solid(4).mass = 0.1;  % kg
smiData.Solid(4).CoM = [0 0 20];  % mm
smiData.Solid(4).MoI = [20 20 5];  % kg*mm^2
smiData.Solid(4).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(4).color = [0.5 0.5 0.5];
smiData.Solid(4).opacity = 1;
smiData.Solid(4).ID = 'Finger*:*Default';


%============= Joint =============%

%Initialize the RevoluteJoint structure array by filling in null values.
smiData.RevoluteJoint(2).Rz.Pos = 0.0;
smiData.RevoluteJoint(2).ID = '';

smiData.RevoluteJoint(1).Rz.Pos = 40;  % deg
smiData.RevoluteJoint(1).ID = '[Arm-1:-:Base-1]';

smiData.RevoluteJoint(2).Rz.Pos = -20;  % deg
smiData.RevoluteJoint(2).ID = '[Arm-1:-:Finger-1]';
