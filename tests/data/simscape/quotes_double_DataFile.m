% Simscape(TM) Multibody(TM) version: 7.2

% Hand-written test data for eqcheck: double-quoted MATLAB strings ("" is a quote inside),
% names with spaces, dots, ^, &, quotes and non-ASCII letters, and a % sign inside a string.

%%%VariableName:smiData


%============= RigidTransform =============%

%Initialize the RigidTransform structure array by filling in null values.
smiData.RigidTransform(3).translation = [0.0 0.0 0.0];
smiData.RigidTransform(3).angle = 0.0;
smiData.RigidTransform(3).axis = [0.0 0.0 0.0];
smiData.RigidTransform(3).ID = "";

%Translation Method - Cartesian
%Rotation Method - Arbitrary Axis
smiData.RigidTransform(1).translation = [0 0 120];  % mm
smiData.RigidTransform(1).angle = 0.25;  % rad
smiData.RigidTransform(1).axis = [0 0.6 0.8];
smiData.RigidTransform(1).ID = "B[Bäse ^&.plate 100%-1:-:O'Brien ""arm""-1]";

smiData.RigidTransform(2).translation = [-10 0 0];  % mm
smiData.RigidTransform(2).angle = 0;  % rad
smiData.RigidTransform(2).axis = [0 0 0];
smiData.RigidTransform(2).ID = "F[Bäse ^&.plate 100%-1:-:O'Brien ""arm""-1]";

smiData.RigidTransform(3).translation = [0 0 0];  % mm
smiData.RigidTransform(3).angle = 0;  % rad
smiData.RigidTransform(3).axis = [0 0 0];
smiData.RigidTransform(3).ID = "RootGround[Bäse ^&.plate 100%-1]";


%============= Solid =============%

%Initialize the Solid structure array by filling in null values.
smiData.Solid(2).mass = 0.0;
smiData.Solid(2).CoM = [0.0 0.0 0.0];
smiData.Solid(2).MoI = [0.0 0.0 0.0];
smiData.Solid(2).PoI = [0.0 0.0 0.0];
smiData.Solid(2).color = [0.0 0.0 0.0];
smiData.Solid(2).opacity = 0.0;
smiData.Solid(2).ID = "";

%Inertia Type - Custom
%Visual Properties - Simple
smiData.Solid(1).mass = 1.25;  % kg
smiData.Solid(1).CoM = [0 0 30];  % mm
smiData.Solid(1).MoI = [900 900 400];  % kg*mm^2
smiData.Solid(1).PoI = [0 0 0];  % kg*mm^2
smiData.Solid(1).color = [0.5 0.5 0.5];
smiData.Solid(1).opacity = 1;
smiData.Solid(1).ID = "Bäse ^&.plate 100%*:*Default";

smiData.Solid(2).mass = 0.75;  % kg
smiData.Solid(2).CoM = [80 0 0];  % mm
smiData.Solid(2).MoI = [100 1800 1800];  % kg*mm^2
smiData.Solid(2).PoI = [0 5 0];  % kg*mm^2
smiData.Solid(2).color = [0.5 0.5 0.5];
smiData.Solid(2).opacity = 1;
smiData.Solid(2).ID = "O'Brien ""arm""*:*Default";


%============= Joint =============%

%Initialize the RevoluteJoint structure array by filling in null values.
smiData.RevoluteJoint(1).Rz.Pos = 0.0;
smiData.RevoluteJoint(1).ID = "";

smiData.RevoluteJoint(1).Rz.Pos = 45;  % deg
smiData.RevoluteJoint(1).ID = "[Bäse ^&.plate 100%-1:-:O'Brien ""arm""-1]";
