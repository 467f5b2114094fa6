# FANUC R-30iB Plus with option R912 (Remote Motion Interface). Check it with
#   linecal doctor configs/hardware/fanuc_rmi_example.yaml
# The controller must be in AUTO with the teach pendant disabled, and no other RMI client
# connected. Older R-30iA / R-J3iB controllers have no RMI (they would need a KAREL socket
# server, which LineCal does not provide).
robot:
  driver: fanuc_rmi
  host: 192.168.1.10
  port: 16001                 # RMI connect port; the controller names the session port (16002)
  model: fanuc_s420if         # configs/robots/fanuc_s420if.yaml: replace its numbers with your controller's
  uframe: 0                   # UFrame 0 = world = the model's base frame
  utool: 1                    # UTool describing the laser's tool frame (same as the model's tool)
  timeout_s: 5
  keepalive_s: 300            # FRC_GetStatus after 5 idle minutes; the controller drops a link after 60
  linear_speed_mm_s: 50
  joint_speed_percent: 10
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
  # repositioning (to a line point, a roll): largest turn of one leg, J1..J6. The thesis's 4 m
  # line (cells/thesis_fanuc.yaml, limits off) needs up to J1 107, J2 56, J3 50, J4 43, J5 146,
  # J6 131 deg between consecutive points and rolls; a roll change may flip the wrist (J4, J6).
  max_move_joint_step_deg: [120, 65, 60, 200, 160, 200]
  joint_margin_deg: 2
  # tool origin box, base frame (at J2 height, 740 mm above the floor), mm. The S-420iF reaches
  # about 2.9 m from the J1 axis; the box keeps the tool in front of the robot and at least
  # 240 mm above the floor, and contains the Table 4.1 line ((-63, -510, -330) .. (2500, 2289,
  # 1027) mm). A robot that starts outside the box must be brought into it from the pendant.
  workspace: [[-800, -3000, -500], [3000, 3000, 2000]]
  max_speed_override_percent: 50
