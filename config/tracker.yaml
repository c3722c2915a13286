# Parameters of the tracker node (an example; load it after the calibration file):
#   ros2 run body_tracker tracker --ros-args --params-file calibration.yaml \
#       --params-file config/tracker.yaml -p initial_pose:=/path/to/init.csv
/**:
  ros__parameters:
    model: walking             # the node's default: walking (16 DOF, Table 1.1); lower_body, full (24 DOF), single_limb
    legs_only: false           # lower_body without torso and head
    particles: 1000
    measurements: []           # empty: the model's default set (walking: edge, ridge, background, template),
                               # without background (and coverage) while 'backgrounds' is empty;
                               # or name a subset of edge, ridge, background, template, coverage
    lambda_edge: 0.9           # dynamic likelihood lambdas (thesis §3.1.3, §4.2)
    lambda_ridge: 0.9
    lambda_background: 0.45
    lambda_template: 0.45
    lambda_coverage: 0.45
    window: 3                  # frames of measurements behind each likelihood mapping
    outlier_z: 2.0             # robust likelihood: no limb costs more than 2 sigmas (.inf = the thesis)
    static_weights: false      # true: the thesis's static limb weights (Tables 3.2, 3.3)
    background_threshold: 0.12 # on intensities in [0, 1]
    exposure: gain             # frames brought to the background's exposure (light changes); thesis = as they are
    joint_limits: anatomical   # ranges a person obeys (walking knee to 1.6 rad); thesis = the thesis's ranges
    ground_sigma: 0.05         # metres: lower ankle near its height above the floor z = 0; 0 = off
    arm_sigma: 0.3             # radians, walking model only: arms swing in opposition about their initial pose; 0 = off
    recovery: true             # detect a lost person (body off the foreground in most views) and search again
    loss_support: 0.4          # a view has lost the body below this fraction of its recent foreground support
    layers: 3                  # annealing layers per frame; 1 = the thesis's CONDENSATION
    position_sigma: 0.02       # prior: metres per frame
    angle_sigma: 0.08          # prior: radians per frame, joints
    root_angle_sigma: 0.03     # prior: radians per frame, world rotation
    neck_sigma: 0.03           # prior: radians per frame, neck joints
    velocity: 0.5              # damped constant velocity, 0 = pure diffusion
    resampling: systematic     # systematic, multinomial, stratified, residual
    estimate: mean             # published state: weighted mean or best particle
    top_k: 10                  # particles in top_particles
    seed: 0
    threads: 0                 # threads of the compiled sample loops (0: one per core)
    backgrounds: []            # one background image (empty scene) per camera, in the calibration's camera
                               # order; empty: no background measurement (the node has no temporal median)
    process_every_set: false   # true: never skip a set (offline replay)
    publish_overlays: false
    world_frame: world
