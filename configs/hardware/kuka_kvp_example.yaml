# KUKA KR C4 (KSS 8.x) through KUKAVARPROXY, with LineCal's KRL program LINECAL loaded and
# running (configs/krl/LINECAL.src/.dat; docs/protocols.md, "KUKA (KUKAVARPROXY)"). Check it with
#   linecal doctor configs/hardware/kuka_kvp_example.yaml
# The controller must be in AUT (or EXT) with the drives on and LINECAL started; KUKAVARPROXY
# running on the KRC's Windows side with TCP 7000 open in its firewall.
robot:
  driver: kuka_kvp
  host: 172.31.1.147
  port: 7000                  # KUKAVARPROXY
  model: kuka_kr210r2700_2    # configs/robots/kuka_kr210r2700_2.yaml: your controller's numbers, its tool the laser
                              # (the TCP taught as TOOL_DATA[1], which LINECAL selects)
  timeout_s: 2                # per variable read or write
  motion_timeout_s: 120       # LC_GO still TRUE this long after a move was started: a robot fault
  idle_reconnect_s: 25        # reopen a link idle this long (the proxy drops clients idle for 30 s)
  # speed: LINECAL's PTP (BAS #VEL_PTP 20 %) at $OV_PRO, which LineCal sets to at most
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
  max_move_joint_step_deg: [30, 60, 75, 200, 100, 200]
  joint_margin_deg: 2
  # tool origin box, base frame (the floor plate), mm. The KR 210 R2700-2 reaches 2.7 m from
  # the A1 axis; the box keeps the tool in front of the robot and at least 300 mm above the floor.
  workspace: [[-500, -2800, 300], [3000, 2800, 2800]]
  max_speed_override_percent: 50
