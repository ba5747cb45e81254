<!-- hapnet's rigid environment in MuJoCo: a fixed wooden plate at 20 mm (docs/devices.md
     §MuJoCo). The probe is hapnet's teleoperator carriage: 2.5 kg on a slide joint along x.
     Contact: solref (timeconst 5 ms, damping ratio 1) with the default solimp gives the 2.5 kg
     probe about 1e5 N/m and 1000 N*s/m, hapnet's plate (1e5 N/m, critically damped). -->
<mujoco model="hapnet-rigid">
  <option timestep="0.0002" gravity="0 0 0"/>
  <worldbody>
    <body name="probe" pos="0 0 0">
      <joint name="probe0" type="slide" axis="1 0 0"/>
      <geom name="probe" type="sphere" size="0.01" mass="2.5"/>
    </body>
    <geom name="plate" type="box" pos="0.035 0 0" size="0.005 0.05 0.05" solref="0.005 1"/>
  </worldbody>
</mujoco>
