# policy_node parameters (vpg_policy): the Q-networks, exploration, learning and checkpoints.
# Loaded after sim_cell.yaml / real_cell.yaml: the cell geometry comes from their "/**" section
# (workspace and heightmap_resolution give the grid size; the jaw, below) and from each Heightmap
# message. The node's declared defaults are these same values.
policy_node:
  ros__parameters:
    # fast: the small CPU FCN pair (default); densenet: the paper's DenseNet-121 trunks at 640x640
    # (tens of seconds to minutes per decision on a 2-core CPU: for comparison or a GPU).
    network: fast
    # vpg (push + grasp Q-learning) | reactive (push = change, grasp = success, supervised)
    # | grasping_only (one grasp FCN, supervised); "grasping-only" is accepted too.
    method: vpg
    # Rotated Q maps per primitive: rotation i is a yaw of i * 2 pi / num_rotations rad.
    num_rotations: 16
    # Q-learning target r + discount * max Q(s').
    discount: 0.5
    # SGD. The paper's lr 1e-4 was for ImageNet-pretrained DenseNets; the from-scratch fast net
    # learned nothing in 200 steps at 1e-4 and reliably at 1e-3 (docs/benchmarks.md). Use 0.0001
    # with network: densenet.
    learning_rate: 0.001
    momentum: 0.9
    weight_decay: 0.00002
    # Epsilon-greedy primitive choice in training: max(explore_start * explore_decay^iteration, explore_end).
    explore_start: 0.5
    explore_end: 0.1
    explore_decay: 0.9998
    # Act only on cells at or near objects (height > mask_height_m, dilated by mask_dilation_m).
    # 5 cm: with guarded descents a push must start beside an object, more than the closed
    # fingers' 12 mm half-thickness away, to push it rather than stop on it (2 cm left a band of
    # 8 mm; random pushes into packed scenes changed them 3 times in 30 against 7 with 5 cm).
    use_object_mask: false
    mask_height_m: 0.01
    mask_dilation_m: 0.05
    # Grasp only within this height (m) of the highest cell (0 = anywhere): piles come apart from
    # the top, so a grasp does not lift what lies on the grasped object (docs/results.md).
    grasp_top_layer_m: 0.02
    # Skip grasps whose jaws would close on two objects the heightmap shows apart. The jaw is the
    # cell's ("/**" of sim_cell.yaml / real_cell.yaml): jaw_opening_m = gripper_open_width_m,
    # jaw_grasp_depth_m = grasp_depth_m, jaw_pad_width_m = finger_pad_width_m, the executor's own
    # numbers. Not set here, so that they follow the cell; `vpg evaluate` sets them from a
    # checkpoint (policy_node:jaw_opening_m=...) to test a model with the jaw it was trained with.
    single_object_grasps: true
    # Raised cells of two colours between the jaws are two objects (0 = heights only, the default:
    # real objects are not flat-coloured blocks; 0.03 is the rule tuned on the sim's blocks).
    jaw_colour_tolerance: 0.0
    # Which pushes earn 0.5: changed (the paper's: any push that changes the scene) or in_view
    # (only one that keeps its objects in the workspace: the occupied top view may shrink by at most
    # push_loss_tolerance; an empty workspace then has no future value). vpg only.
    push_reward: changed
    push_loss_tolerance: 0.05
    # Prioritised replay: transitions kept (about 250 KB each) and the power-law exponent.
    replay_capacity: 4000
    replay_power: 2.0
    huber_delta: 1.0
    seed: 1234
    # cpu | cuda | auto (CUDA when present, never required).
    device: auto
    num_threads: 2
    # Checkpoint to start from and to return to on /vpg/reset_weights ("" = seeded initial weights).
    # Relative paths: from the working directory, else from the repository. The shipped policy was
    # trained with the object mask on: evaluate and demo turn it on from the checkpoint's settings.
    weights: weights/vpg_default.pt
    # Learn online from /vpg/transitions (training mode).
    training: false
    # Where training saves latest.pt every save_interval iterations (and at shutdown); "" = never.
    checkpoint_dir: ""
    save_interval: 50
    # Start from checkpoint_dir/latest.pt (optimiser, iteration and replay too) when it exists.
    resume: false
    # select_action refuses a heightmap received longer ago than this, seconds (0 = no limit).
    max_heightmap_age_s: 10.0
    # Recent heightmaps kept by stamp to rebuild training samples from Transition messages.
    heightmap_buffer: 16
    # Publish /vpg/q_maps/push and /vpg/q_maps/grasp (rgb8 heat maps of the best rotation).
    publish_q_maps: true
    # The cells this node serves and learns from, comma-separated (cell_1,cell_2: their
    # /cell_<k>/vpg/... names; `vpg launch --cells N` sets it); "" = one cell, this node's own names.
    cells: ""
