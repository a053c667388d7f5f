# Parameters of recorder_node
recorder_node:
  ros__parameters:
    output: recording.mcap
    topics: [transition, action, joint_states, episode, active_task, task_sequence]
    quality: ""
