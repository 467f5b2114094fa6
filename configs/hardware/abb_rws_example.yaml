# ABB IRC5 (RobotWare 6) through Robot Web Services 1.0, with LineCal's RAPID module loaded in
# T_ROB1 and running (configs/rapid/LineCal.mod; docs/protocols.md, "ABB (Robot Web Services)").
# Check it with
#   linecal doctor configs/hardware/abb_rws_example.yaml
# The controller must be in AUTO with the motors on and the module started; the RWS user needs
# the grants listed in docs/protocols.md. RobotWare 7 / OmniCore (RWS 2.0) is not supported.
robot:
  driver: abb_rws
  host: 192.168.125.10        # the controller's WAN port
  port: 80                    # RWS 1.0 (HTTP)
  model: abb_irb4600_60_205   # configs/robots/abb_irb4600_60_205.yaml: your controller's numbers, its tool the laser
  user: Default User          # RWS digest login: RobotWare's default user; better a user of its own
  password: robotics
  timeout_s: 5                # per HTTP request
  motion_timeout_s: 120       # lc_go still 1 this long after a move was started: a robot fault
  # speed: the module's lc_speed at the speed ratio, which LineCal sets to at most
  # safety.max_speed_override_percent; linear_speed_mm_s / joint_speed_percent are not used
cameras:                      # slot 1: screen 1 (direct); slot 2: screen 2 (mirrored by the beam splitter)
  - kind: genicam             # EO-5012 = IDS uEye: GenTL through IDS peak (pip install 'linecal[genicam]')
    cti: /opt/ids-peak/lib/x86_64-linux-gnu/ids_u3vgentl.cti
    serial_number: "4104000001"
    exposure_us: 20000
    gain_db: 0
    pixel_format: Mono12
    # trigger: software        # on both cameras: exposed together, a reading's frame pair in one
    #                          # frame time (default free_run: one camera after the other)
  - kind: genicam
    cti: /opt/ids-peak/lib/x86_64-linux-gnu/ids_u3vgentl.cti
    serial_number: "4104000002"
    exposure_us: 20000
    gain_db: 0
    pixel_format: Mono12
    # trigger: software
# The cell's own data (a night refuses to start without box and both calibrations; doctor lists
# what is missing). Calibrate each camera with the printed target (docs/targets/):
#   linecal cameras calibrate THIS.yaml --camera 1 target_1_*.png   (writes cameras[0].calibration)
# box:
#   screen1_distance_mm: 500        # tool origin -> screen 1 along the beam (measured)
#   screen2_distance_mm: 650        # tool origin -> splitter -> screen 2 (unfolded)
#   splitter_distance_mm: 380
#   nominal_joints_deg: [..6]       # taught on the pendant (drivers/hardware_config.py)
# repeatability: {reading_mm: 0.004, reading_gamma_deg: 0.006, joint_deg: 0.0005}
safety:
  allow_motion: false         # switch on only once doctor is clean and the cell is guarded
  # adjustment jogs (env steps, policies): per jog, from where the tool stands to where it stops
  max_jog_mm: 5
  max_jog_deg: 2
  max_jog_joint_step_deg: 10  # no joint may turn more for one jog (singularity guard)
  max_backlash_approach_deg: 0.5   # largest back-off of the backlash approach (thesis 5.1.3)
  max_jog_drift_mm: 100       # farthest a run of jogs may take the tool from the last reposition
  # repositioning (to a line point, a roll): largest turn of one leg, J1..J6; a roll change may
  # flip the wrist (J4, J6)
  max_move_joint_step_deg: [45, 90, 90, 200, 100, 250]
  joint_margin_deg: 2
  # tool origin box, base frame (the floor plate), mm. The IRB 4600-60/2.05 reaches 2.05 m from
  # the axis 1; the box keeps the tool in front of the robot and at least 300 mm above the floor.
  workspace: [[-500, -2200, 300], [2300, 2200, 2400]]
  max_speed_override_percent: 50
