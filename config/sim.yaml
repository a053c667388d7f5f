# Parameters of sim_node (ros2 run ssrl_ros sim_node --ros-args --params-file config/sim.yaml)
sim_node:
  ros__parameters:
    family: cheetah-vel
    task_index: 0
    sequence_seed: 0
    n_tasks: 5
    sequence_file: ""
    mode: lockstep
    max_episode_steps: 1000
    seed: 0
    serve_switch_task: true
    publish_joint_states: true
