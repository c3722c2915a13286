# Parameters of the tracker node, every one at its default.  Generated from
# body_tracker/settings.py by `python -m body_tracker.settings --yaml > config/tracker.yaml`;
# test/test_settings.py fails when this file and the schema differ.  Load it after the
# calibration file:
#   ros2 run body_tracker tracker --ros-args --params-file calibration.yaml \
#       --params-file config/tracker.yaml -p initial_pose:=/path/to/init.csv
/**:
  ros__parameters:

    # the filter (also body-tracker track's options)
    # model: body model: walking (16 DOF, Table 1.1), lower_body, full (26 DOF, 28 with the spine),
    # single_limb (one of walking, lower_body, single_limb, full)
    model: walking
    # legs_only: lower_body without torso and head (pelvis, thighs, calves)
    legs_only: false
    # spine: full model: a 2-DOF spine halfway up the torso (the chest bends over its lower half);
    # off: the thesis's rigid torso
    spine: true
    # joint_limits: anatomical: ranges a person obeys (a walking knee to 1.6 rad); thesis: the thesis's (one
    # of anatomical, thesis)
    joint_limits: anatomical
    # particles: number of particles (0: by model, full 2000, the others 1000) [0, 1000000]
    particles: 0
    # layers: annealing layers per frame (1: plain CONDENSATION, as in the thesis) [1, 20]
    layers: 3
    # survival: annealing: fraction of particles effectively kept per layer (0, 1]
    survival: 0.5
    # anneal_scale: annealing: prior noise scale per layer (0, 1]
    anneal_scale: 0.5
    # resampling: resampling scheme (one of systematic, multinomial, stratified, residual)
    resampling: systematic
    # ess_threshold: resample when the effective sample size is below this fraction of the particles (1:
    # always) [0, 1]
    ess_threshold: 1.0
    # estimate: published state: weighted mean or best particle (one of mean, best)
    estimate: mean
    # top_k: particles in top_particles (and the estimate's top states) [1, 10000]
    top_k: 10
    # seed: random seed of the filter [0, 2147483647]
    seed: 0
    # threads: threads of the compiled loops and the map threads (0: one per core; in the tracker node
    # one fewer, for the nodes that share the cores); numba's setting is per process [0, 1024]
    threads: 0
    # position_sigma: prior: metres per frame, world position [0, 10]
    position_sigma: 0.02
    # angle_sigma: prior: radians per frame, joint angles [0, 3.2]
    angle_sigma: 0.08
    # root_angle_sigma: prior: radians per frame, world rotation (and the full model's spine) [0, 3.2]
    root_angle_sigma: 0.03
    # neck_sigma: prior: radians per frame, the neck's joints (the head rides the torso) [0, 3.2]
    neck_sigma: 0.03
    # velocity: prior: damped constant velocity (0: pure diffusion, the thesis; 1: full constant
    # velocity; negative: by model, full 0.25, the others 0.5) [-1, 1]
    velocity: -1.0
    # adapt_gain: prior: adaptive noise, each DOF's sigma this many times the estimate's recent speed per
    # frame (0: off, the configured sigmas; negative: by model, full 2.0, the others 0) [-1,
    # 100]
    adapt_gain: -1.0
    # adapt_frames: prior: frames over which the adaptive noise measures the estimate's speed [1, 1000]
    adapt_frames: 10
    # adapt_floor: prior: adaptive noise at least this times the configured sigma [0, 1]
    adapt_floor: 0.5
    # adapt_ceiling: prior: adaptive noise at most this times the configured sigma [1, 100]
    adapt_ceiling: 1.0
    # stance_share: prior: share of the particles whose stance foot (the estimate's lower ankle) stays
    # planted through the diffusion (0: off) [0, 1]
    stance_share: 0.0
    # stance_speed: prior: metres per frame the estimate's stance ankle may move and still be planted [0,
    # inf]
    stance_speed: 0.03
    # stance_margin: prior: metres the other ankle must be higher than the stance ankle for it to be planted
    # (not in double support) [0, inf]
    stance_margin: 0.05
    # stance_anchor: prior: where a planted foot is held: particle (each particle's ankle before the step) or
    # landing (the estimate's ankle when it became the stance foot) (one of particle, landing)
    stance_anchor: particle
    # stance_method: prior: how a planted foot is held: leg (the stance leg's hip and knee angles solved for
    # it) or root (the whole body shifted) (one of leg, root)
    stance_method: leg
    # measurements: subset of edge, ridge, background, template, coverage (empty: the thesis's four and
    # coverage for walking and full, else edge and background; the node leaves out background
    # and coverage while 'backgrounds' is empty)
    measurements: []
    # lambda_edge: lambda of the edge likelihood (§3.1.3) (0, 1)
    lambda_edge: 0.9
    # lambda_ridge: lambda of the ridge likelihood (§3.1.3) (0, 1)
    lambda_ridge: 0.9
    # lambda_background: lambda of the background likelihood (§3.1.3) (0, 1)
    lambda_background: 0.45
    # lambda_template: lambda of the template likelihood (§3.1.3) (0, 1)
    lambda_template: 0.45
    # lambda_coverage: lambda of the coverage likelihood (§3.1.3) (0, 1)
    lambda_coverage: 0.45
    # window: frames of measurements behind each likelihood mapping [1, 1000]
    window: 3
    # refit_every: frames between refits of each likelihood's mu and sigma [1, 1000]
    refit_every: 1
    # outlier_z: robust likelihood: no limb costs more than this many sigmas (inf: the thesis's mapping)
    # (0, inf]
    outlier_z: 2.0
    # background_threshold: background subtraction threshold (nu of §2.2.3) on intensities in [0, 1] (0, 1)
    background_threshold: 0.08
    # exposure: gain: frames brought to the background's (or first frame's) exposure before measuring;
    # thesis: measured as they are (one of gain, thesis)
    exposure: gain
    # ghost: a background estimated from the sequence (offline track): background: taken as it is
    # (the thesis); person: its pixels that still show the person at the initial pose count as
    # foreground until the estimate leaves them, and where it shows the person in the first
    # frame's colours, foreground is told by colour (a person who stays in place: treadmill,
    # balance); auto: person where the person stays in place and the initial pose is given or
    # found on the still-pixel mode, else background (offline track, and the node with
    # background_sets: its backgrounds are otherwise images of the empty scene) (one of auto,
    # person, background)
    ghost: auto
    # static_weights: the thesis's static limb weights (Tables 3.2, 3.3); false: every limb alike
    static_weights: false
    # view_weights: weigh each limb per camera by how well it is seen (§3.2.1); false: static limb weights
    # only
    view_weights: true
    # occlusion: test samples for self-occlusion; false: ignore it
    occlusion: true
    # sample_spacing: the measurements' samples this many times farther apart than their defined densities (1:
    # as defined; 2: about a quarter of a large limb's interior samples and half its
    # silhouette samples, for live cameras that need the speed) [1, 4]
    sample_spacing: 1.0
    # ground_sigma: metres: the lower ankle stays near its height over the floor: z = 0, or where the
    # initial pose stands where its lower ankle is over 3 cm off that height (0 or inf: off)
    # [0, inf]
    ground_sigma: 0.05
    # arm_sigma: radians: the arms swing in opposition about their initial pose (walking model; 0 or inf:
    # off) [0, inf]
    arm_sigma: 0.3
    # temper: final weights: the likelihood to this power (1: plain weighting; 0: by model, full 0.3,
    # the others 1) [0, 1]
    temper: 0.0
    # target_ess: final weights tempered further to keep this fraction of the particles effective (0: off)
    # [0, 1]
    target_ess: 0.0
    # islands: particles in this many groups that never mix, each resampled and weighed as a filter of
    # its own; the estimate is their mean (1: one filter; 0: 1, but tracked both ways (track's
    # backward pass) the full model 3) [0, 64]
    islands: 0
    # shape: limb radii: stature proportions, or fit to the first frame's silhouettes (needs
    # backgrounds) (one of stature, fit)
    shape: stature
    # torso_scale: the torso's radii (width and depth) times this over the stature proportions (1: the
    # proportions; more for a person whose trunk is wider) [0.5, 2]
    torso_scale: 1.0
    # recovery: detect a lost person (body off the foreground in most views) and search again around the
    # foreground
    recovery: true
    # loss_support: a view has lost the body below this fraction of its recent median foreground support (0,
    # 1)
    loss_support: 0.4
    # recovery_history: frames tracked behind each view's reference (median) support [1, 100000]
    recovery_history: 30
    # recovery_frames: frames of widened prior noise after a re-spread; the re-spread period while lost [1,
    # 100000]
    recovery_frames: 5
    # recovery_noise: prior noise factor during those frames [1, 10]
    recovery_noise: 2.0
    # spread_fraction: fraction of the particles re-spread around the foreground (0, 1]
    spread_fraction: 0.5
    # spread_position: metres: the re-spread's noise on the root's x and y [0, inf]
    spread_position: 0.15
    # limb_search: search again for an arm or leg the estimate left: each frame, poses of each arm (and
    # forearm) drawn within the joint limits are scored by the foreground the rest of the body
    # leaves unexplained; where one explains much more than the estimate's, part of the
    # particles take it (arms; limbs: the legs too; off; auto: by model, full arms, the others
    # off) (one of auto, off, arms, limbs)
    limb_search: auto
    # spread_angle: radians: the re-spread's noise on the joints and yaw [0, inf]
    spread_angle: 0.2

    # the node's own
    # initial_pose: joints CSV holding the initial pose (or give initial_joints), or 'auto': found from the
    # foreground of the first sets (needs backgrounds or background_sets; initialisation.py)
    initial_pose: ""
    # initial_frame: row (frame) of initial_pose to start from [0, 1000000000]
    initial_frame: 0
    # initial_joints: 45 doubles: the 15 joints x, y, z (alternative to initial_pose)
    initial_joints: []
    # backgrounds: one background image file per camera, in the calibration's camera order (an empty
    # scene); needed by the background and coverage measurements (or background_sets)
    backgrounds: []
    # background_sets: without backgrounds: hold this many of the first sets and estimate each camera's
    # background from them (the temporal median, with initial_pose auto the still-pixel mode;
    # the person must uncover the scene behind them while they are held), then track from the
    # first (0: no background, background and coverage left out) [0, 100000]
    background_sets: 0
    # output_csv: also append the estimated joints to this CSV (a new file gets the header; an existing
    # joints CSV is appended to; any other file is refused)
    output_csv: ""
    # overlay_dir: also write overlay PNGs into this existing directory
    overlay_dir: ""
    # publish_overlays: publish overlay/<camera>/image_raw
    publish_overlays: false
    # overlay_particles: particles drawn on overlays [0, 1000]
    overlay_particles: 10
    # input_prefix: namespace of the synchronized image topics
    input_prefix: synchronized
    # silent_after: seconds without images from matched publishers before the image topics are warned about
    # and subscribed again (a killed or restarted synchronizer) [0.1, 1e+06]
    silent_after: 3.0
    # body_frame: frame of the body root (pelvis) in body_pose, TF and the URDF
    body_frame: base_link
    # joint_state_layout: joint_states holds the joint angles only (the URDF's joints; the root pose is
    # body_pose), or 'full': every degree of freedom, root position and Euler angles first
    # (one of angles, full)
    joint_state_layout: angles
    # process_every_set: queue every set (replay) instead of keeping only the newest
    process_every_set: false
    # max_queued_sets: complete sets waiting for a step kept at most with process_every_set (the oldest is
    # dropped first) [1, 100000]
    max_queued_sets: 200
    # max_waiting_sets: stamps whose sets are still incomplete kept at most (the oldest is dropped first) [1,
    # 10000]
    max_waiting_sets: 60
    # time_jump_images: this many images in a row on one topic, each older than the topic's last but newer than
    # the one before, mean time went back (one old image alone is a stray and is dropped) [1,
    # 1000]
    time_jump_images: 2
    # on_time_jump: when time goes back (a looping replay, a restarted bag or camera): re-initialise from
    # the initial pose, or keep tracking from the last estimate (one of initial_pose, keep)
    on_time_jump: initial_pose
    # fps: frame rate for CSV frame numbers (0: count sets) [0, 10000]
    fps: 30.0
    # exit_after: stop after this many sets (0: never) [0, 1000000000]
    exit_after: 0
    # progress_period: seconds between progress lines in the log (0: none) [0, 1e+06]
    progress_period: 10.0
