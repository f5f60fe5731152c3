# The whole graph on one car: the full car (ride and handling coupled, config/vehicles/
# limousine.yaml) drives the ISO 3888-1 double lane change at 80 km/h over a rough ISO 8608
# class C road, tyres that leave the ground and end stops on, and the rear-right wheel's torque
# actuator fails completely at 2.5 s, in the middle of the lane change. Every controller runs:
# suspension_lqr_node (LQR active suspension), yaw_smc_node (reliable SMC) and fdd_node (fault
# detection on the wheel-speed residuals, whose verdict RSMC uses), with recorder_node.
# Without the fault and without controllers: full_iso3888_rough_80kmh.yaml.
# What it shows (chassis-lab offline of this file, the graph gives the same): the FDD flags rr at
# 3.30 s and RSMC takes the wheel out; side slip stays small (peak 0.039 rad), but yaw control
# follows the path worse than the driver alone (16 cones hit, 9 with --controller none): the
# thesis' reference, designed on the handling car's static loads, does not match a pure-pursuit
# driver on a rolling, load-transferring car (docs/results_dyc.md, ISO 3888-1 section).
chassis_lab:
  ros__parameters:
    description: "whole graph: full car, ISO 3888-1 at 80 km/h on ISO class C, LQR + RSMC + FDD, rear-right outage at 2.5 s"
    controllers: lqr,rsmc        # fdd_node comes with rsmc
/**:
  ros__parameters:
    vehicle: limousine
    beta_max: 0.1745
plant_node:
  ros__parameters:
    model: full
    faults: torque_rr:outage@2.5
    speed: 22.222222222222222   # m/s = 80 km/h
    duration: 7.5               # s
    dt: 0.001
    handling:
      # The thesis' pure slip, not the full car's default friction ellipse: the yaw law and the FDD
      # model pure slip by default, and on the ellipse this car defeats them (RSMC: β 3.14 rad,
      # a spin; all four wheels flagged; the driver alone keeps β at 0.017 rad).
      combined_slip: pure
    ride:
      tyre_contact: unilateral
      end_stops: true
    road:
      type: iso8608
      mu: 1.0
      iso8608:
        class: C
        seed: 3
    driver:
      type: iso3888_1
      run_in: 20.0
      lookahead: 6.0
      lookahead_gain: 0.3
      margin_use: 0.8
