# Parameters of policy_node
policy_node:
  ros__parameters:
    checkpoint: ""
    task_index: -1
    serve_switch_task: true
    follow_learner: true
