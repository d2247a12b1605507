<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<SimscapeMultibodyImportXML version="2.0" xmlns="urn:mathworks:SimscapeMultibody:import">
<!-- Hand-written test data for eqcheck: the companion of subassembly_DataFile.m, at its export pose (15 deg). -->
<Created by="eqcheck tests" using="hand" from="python"/>
<ModelUnits mass="kilogram" length="millimeter"/>
<DataUnits mass="kilogram" length="meter"/>
<RootAssembly name="subassembly" uid="subassembly" version="1">
<InstanceTree>
<Instance name="Frame-1" uid="Frame-1" entityUid="Frame" grounded="true" rigid="true">
<Transform>
<Rotation>0.9800665778412416 -0.19866933079506122 0.0 0.19866933079506122 0.9800665778412416 0.0 0.0 0.0 1.0</Rotation>
<Translation>0.05 -0.02 0.0</Translation>
</Transform>
<Instance name="Post" uid="Post" entityUid="Post*:*Default" grounded="true">
<Transform>
<Rotation>1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0</Rotation>
<Translation>0.0 0.0 0.1</Translation>
</Transform>
</Instance>
<Instance name="Foot plate" uid="Foot plate" entityUid="Plate*:*Default">
<Transform>
<Rotation>0.9210609940028851 -0.3894183423086505 0.0 0.3894183423086505 0.9210609940028851 0.0 0.0 0.0 1.0</Rotation>
<Translation>0.0 0.0 -0.005</Translation>
</Transform>
</Instance>
</Instance>
<Instance name="Upper-1" uid="Upper-1" entityUid="Upper" rigid="true">
<Transform>
<Rotation>0.9466716190196008 -0.19866933079506124 -0.25365989581376547 0.1918998375065158 0.9800665778412416 -0.05141940648753457 0.25881904510252074 -3.782993219895357e-18 0.9659258262890683</Rotation>
<Translation>0.05 -0.02 0.2</Translation>
</Transform>
<Instance name="Tube-1" uid="Tube-1" entityUid="Tube*:*Default" grounded="true">
<Transform>
<Rotation>1.1102230246251565e-16 0.0 1.0 0.0 1.0 0.0 -1.0 0.0 1.1102230246251565e-16</Rotation>
<Translation>0.0 0.0 0.0</Translation>
</Transform>
</Instance>
<Instance name="Pair-1" uid="Pair-1" entityUid="Pair" rigid="true">
<Transform>
<Rotation>1.0 0.0 0.0 0.0 0.8775825618903728 -0.479425538604203 0.0 0.479425538604203 0.8775825618903728</Rotation>
<Translation>0.0 0.0 0.3</Translation>
</Transform>
<Instance name="Plate-1" uid="Plate-1" entityUid="Plate*:*Default" grounded="true">
<Transform>
<Rotation>1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0</Rotation>
<Translation>0.02 0.0 0.0</Translation>
</Transform>
</Instance>
<Instance name="Plate-2" uid="Plate-2" entityUid="Plate*:*Default">
<Transform>
<Rotation>-1.0 -1.2246467991473532e-16 0.0 1.2246467991473532e-16 -1.0 0.0 0.0 0.0 1.0</Rotation>
<Translation>-0.02 0.0 0.0</Translation>
</Transform>
</Instance>
</Instance>
</Instance>
</InstanceTree>
</RootAssembly>
<Assemblies>
<Assembly name="Frame" uid="Frame" version="1"/>
<Assembly name="Upper" uid="Upper" version="1"/>
<Assembly name="Pair" uid="Pair" version="1"/>
</Assemblies>
<Parts>
<Part name="Post" uid="Post*:*Default" version="1">
<ModelUnits mass="kilogram" length="millimeter"/>
<MassProperties>
<Mass>2.0</Mass>
<CenterOfMass>0.0 0.0 0.0</CenterOfMass>
<Inertia>0.02 0.02 0.002 0.0 0.0 0.0</Inertia>
</MassProperties>
</Part>
<Part name="Plate" uid="Plate*:*Default" version="1">
<ModelUnits mass="kilogram" length="millimeter"/>
<MassProperties>
<Mass>0.5</Mass>
<CenterOfMass>0.0 0.0 0.0025</CenterOfMass>
<Inertia>0.00039999999999999996 0.00039999999999999996 0.0007999999999999999 0.0 0.0 0.0</Inertia>
</MassProperties>
</Part>
<Part name="Tube" uid="Tube*:*Default" version="1">
<ModelUnits mass="kilogram" length="millimeter"/>
<MassProperties>
<Mass>1.0</Mass>
<CenterOfMass>0.15 0.0 0.0</CenterOfMass>
<Inertia>9.999999999999999e-05 0.0075 0.0075 0.0 0.0 0.0</Inertia>
</MassProperties>
</Part>
</Parts>
</SimscapeMultibodyImportXML>
