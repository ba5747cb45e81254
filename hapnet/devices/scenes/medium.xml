<!-- hapnet's medium environment in MuJoCo: a 0.1 kg plate at 20 mm on a spring of 250 N/m with
     5.0 N*s/m of damping (hapnet's medium: the paper's compliance, 10 % of critical damping on the
     2.5 kg carriage), touched by the probe (docs/devices.md §MuJoCo). The probe's contact with
     the plate is stiff (timeconst 1 ms on the contact's 0.096 kg: about 1e5 N/m, 0.25 % of the
     spring's compliance), so the spring is what the probe feels. -->
<mujoco model="hapnet-medium">
  <option timestep="0.0002" gravity="0 0 0"/>
  <worldbody>
    <body name="probe" pos="0 0 0">
      <joint name="probe0" type="slide" axis="1 0 0"/>
      <geom name="probe" type="sphere" size="0.01" mass="2.5"/>
    </body>
    <body name="plate" pos="0.035 0 0">
      <joint name="spring" type="slide" axis="1 0 0" stiffness="250" damping="5.0"/>
      <geom name="plate" type="box" size="0.005 0.05 0.05" mass="0.1" solref="0.001 1"/>
    </body>
  </worldbody>
</mujoco>
