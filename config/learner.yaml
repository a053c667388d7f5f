# Parameters of learner_node
learner_node:
  ros__parameters:
    bags: bags/cheetah-vel/mr
    method: ss-rl
    scale: bench
    seed: 0
    steps: 0
    lambda_r: -1.0
    run_dir: ""
    autostart: true
