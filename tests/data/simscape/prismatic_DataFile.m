% Simscape(TM) Multibody(TM) version: 7.2

% Hand-written test data for eqcheck: a carriage on a rail (one prismatic joint), the slide
% direction tilted by the base frame, and a revolute joint on the carriage.

%%%VariableName:smiData


%============= RigidTransform =============%

%Initialize the RigidTransform structure array by filling in null values.
smiData.RigidTransform(5).translation = [0.0 0.0 0.0];
smiData.RigidTransform(5).angle = 0.0;
smiData.RigidTransform(5).axis = [0.0 0.0 0.0];
smiData.RigidTransform(5).ID = '';

%Translation Method - Cartesian
%Rotation Method - Arbitrary Axis
smiData.RigidTransform(1).translation = [0 40 20];  % mm
smiData.RigidTransform(1).angle = 60;  % deg
smiData.RigidTransform(1).axis = [0 1 0];
smiData.RigidTransform(1).ID = 'B[Rail-1:-:Carriage-1]';

smiData.RigidTransform(2).translation = [5 0 -3];  % mm
smiData.RigidTransform(2).angle = 1.2;  % rad
smiData.RigidTransform(2).axis = [0.6 0 0.8];
smiData.RigidTransform(2).ID = 'F[Rail-1:-:Carriage-1]';

smiData.RigidTransform(3).translation = [10 10 10];  % mm
smiData.RigidTransform(3).angle = 0;  % rad
smiData.RigidTransform(3).axis = [0 0 0];
smiData.RigidTransform(3).ID = 'B[Carriage-1:-:Pendulum-1]';

smiData.RigidTransform(4).translation = [0 -50 0];  % mm
smiData.RigidTransform(4).angle = 0.7;  % rad
smiData.RigidTransform(4).axis = [1 0 0];
smiData.RigidTransform(4).ID = 'F[Carriage-1:-:Pendulum-1]';

smiData.RigidTransform(5).translation = [100 0 0];  % mm
smiData.RigidTransform(5).angle = 0;  % rad
smiData.RigidTransform(5).axis = [0 0 0];
smiData.RigidTransform(5).ID = 'RootGround[Rail-1]';


%============= Solid =============%

%Initialize the Solid structure array by filling in null values.
smiData.Solid(3).mass = 0.0;
smiData.Solid(3).CoM = [0.0 0.0 0.0];
smiData.Solid(3).MoI = [0.0 0.0 0.0];
smiData.Solid(3).PoI = [0.0 0.0 0.0];
smiData.Solid(3).color = [0.0 0.0 0.0];
smiData.Solid(3).opacity = 0.0;
smiData.Solid(3).ID = '';

%Inertia Type - Custom
%Visual Properties - Simple
smiData.Solid(1).mass = 3;  % kg
smiData.Solid(1).CoM = [0 0 0];  % mm
smiData.Solid(1).MoI = [3000 3000 3000];  % kg*mm^2
smiData.Solid(1).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(1).color = [0.5 0.5 0.5];
smiData.Solid(1).opacity = 1;
smiData.Solid(1).ID = 'Rail*:*Default';

smiData.Solid(2).mass = 0.8;  % kg
smiData.Solid(2).CoM = [1 2 3];  % mm
smiData.Solid(2).MoI = [800 900 1000];  % kg*mm^2
smiData.Solid(2).PoI = [10 -20 30];  % kg*mm^2
smiData.Solid(2).color = [0.5 0.5 0.5];
smiData.Solid(2).opacity = 1;
smiData.Solid(2).ID = 'Carriage*:*Default';

smiData.Solid(3).mass = 0.3;  % kg
smiData.Solid(3).CoM = [0 -25 0];  % mm
smiData.Solid(3).MoI = [100 20 100];  % kg*mm^2
smiData.Solid(3).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(3).color = [0.5 0.5 0.5];
smiData.Solid(3).opacity = 1;
smiData.Solid(3).ID = 'Pendulum*:*Default';


%============= Joint =============%

%Initialize the PrismaticJoint structure array by filling in null values.
smiData.PrismaticJoint(1).Pz.Pos = 0.0;
smiData.PrismaticJoint(1).ID = '';

smiData.PrismaticJoint(1).Pz.Pos = 25;  % mm
smiData.PrismaticJoint(1).ID = '[Rail-1:-:Carriage-1]';


%Initialize the RevoluteJoint structure array by filling in null values.
smiData.RevoluteJoint(1).Rz.Pos = 0.0;
smiData.RevoluteJoint(1).ID = '';

smiData.RevoluteJoint(1).Rz.Pos = -35;  % deg
smiData.RevoluteJoint(1).ID = '[Carriage-1:-:Pendulum-1]';
