% Simscape(TM) Multibody(TM) version: 7.2

% Hand-written test data for eqcheck: rigid sub-assemblies. Frame-1 (grounded) holds "Post" and
% "Foot plate"; Upper-1 holds Tube-1 and the nested rigid sub-assembly Pair-1 (two instances of
% the same part). Instance names "Post" and "Foot plate" do not follow the SolidWorks convention:
% only the XML (subassembly.xml) maps them to their parts.

%%%VariableName:smiData


%============= RigidTransform =============%

%Initialize the RigidTransform structure array by filling in null values.
smiData.RigidTransform(9).translation = [0.0 0.0 0.0];
smiData.RigidTransform(9).angle = 0.0;
smiData.RigidTransform(9).axis = [0.0 0.0 0.0];
smiData.RigidTransform(9).ID = '';

%Translation Method - Cartesian
%Rotation Method - Arbitrary Axis
smiData.RigidTransform(1).translation = [0 0 200];  % mm
smiData.RigidTransform(1).angle = 90;  % deg
smiData.RigidTransform(1).axis = [1 0 0];
smiData.RigidTransform(1).ID = 'B[Frame-1:-:Upper-1]';

smiData.RigidTransform(2).translation = [0 0 0];  % mm
smiData.RigidTransform(2).angle = 90;  % deg
smiData.RigidTransform(2).axis = [1 0 0];
smiData.RigidTransform(2).ID = 'F[Frame-1:-:Upper-1]';

smiData.RigidTransform(3).translation = [0 0 100];  % mm
smiData.RigidTransform(3).angle = 0;  % rad
smiData.RigidTransform(3).axis = [0 0 0];
smiData.RigidTransform(3).ID = 'AssemblyGround[Frame-1:Post]';

smiData.RigidTransform(4).translation = [0 0 -5];  % mm
smiData.RigidTransform(4).angle = 0.4;  % rad
smiData.RigidTransform(4).axis = [0 0 1];
smiData.RigidTransform(4).ID = 'AssemblyGround[Frame-1:Foot plate]';

smiData.RigidTransform(5).translation = [0 0 0];  % mm
smiData.RigidTransform(5).angle = 90;  % deg
smiData.RigidTransform(5).axis = [0 1 0];
smiData.RigidTransform(5).ID = 'AssemblyGround[Upper-1:Tube-1]';

smiData.RigidTransform(6).translation = [0 0 300];  % mm
smiData.RigidTransform(6).angle = 0.5;  % rad
smiData.RigidTransform(6).axis = [1 0 0];
smiData.RigidTransform(6).ID = 'AssemblyGround[Upper-1:Pair-1]';

smiData.RigidTransform(7).translation = [20 0 0];  % mm
smiData.RigidTransform(7).angle = 0;  % rad
smiData.RigidTransform(7).axis = [0 0 0];
smiData.RigidTransform(7).ID = 'AssemblyGround[Upper-1:Pair-1:Plate-1]';

smiData.RigidTransform(8).translation = [-20 0 0];  % mm
smiData.RigidTransform(8).angle = 180;  % deg
smiData.RigidTransform(8).axis = [0 0 1];
smiData.RigidTransform(8).ID = 'AssemblyGround[Upper-1:Pair-1:Plate-2]';

smiData.RigidTransform(9).translation = [50 -20 0];  % mm
smiData.RigidTransform(9).angle = 0.2;  % rad
smiData.RigidTransform(9).axis = [0 0 1];
smiData.RigidTransform(9).ID = 'RootGround[Frame-1]';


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
smiData.Solid(1).mass = 2;  % kg
smiData.Solid(1).CoM = [0 0 0];  % mm
smiData.Solid(1).MoI = [20000 20000 2000];  % kg*mm^2
smiData.Solid(1).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(1).ID = 'Post*:*Default';

smiData.Solid(2).mass = 0.5;  % kg
smiData.Solid(2).CoM = [0 0 2.5];  % mm
smiData.Solid(2).MoI = [400 400 800];  % kg*mm^2
smiData.Solid(2).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(2).ID = 'Plate*:*Default';

smiData.Solid(3).mass = 1;  % kg
smiData.Solid(3).CoM = [150 0 0];  % mm
smiData.Solid(3).MoI = [100 7500 7500];  % kg*mm^2
smiData.Solid(3).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(3).ID = 'Tube*:*Default';


%============= Joint =============%

%Initialize the RevoluteJoint structure array by filling in null values.
smiData.RevoluteJoint(1).Rz.Pos = 0.0;
smiData.RevoluteJoint(1).ID = '';

smiData.RevoluteJoint(1).Rz.Pos = 15;  % deg
smiData.RevoluteJoint(1).ID = '[Frame-1:-:Upper-1]';
