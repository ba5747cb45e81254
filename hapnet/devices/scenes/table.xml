<!-- A richer remote scene: the probe (a 2.5 kg sphere on a slide joint along x, 15 mm above a
     table) pushes a 0.5 kg box that rests on the table 20 mm ahead and slides on it with
     friction 0.5 (about 2.5 N to keep it moving); gravity on (docs/devices.md §MuJoCo). -->
<mujoco model="hapnet-table">
  <option timestep="0.0002"/>
  <worldbody>
    <geom name="table" type="plane" size="0.5 0.5 0.01" pos="0 0 -0.015" friction="0.5"/>
    <body name="probe" pos="0 0 0">
      <joint name="probe0" type="slide" axis="1 0 0"/>
      <geom name="probe" type="sphere" size="0.01" mass="2.5" contype="1" conaffinity="1"/>
    </body>
    <body name="box" pos="0.045 0 0">
      <freejoint/>
      <geom name="box" type="box" size="0.015 0.015 0.015" mass="0.5" friction="0.5"
            solref="0.002 1"/>
    </body>
  </worldbody>
</mujoco>
