# taskpose-evaluate: the decision experiment of a task (BE, VC, GU, Ours on the same trials), its
# tables and plot. The experiment's keys come from conf/experiment/<task>.yaml:
#   taskpose-evaluate                      # the grasp experiment (the seed paper's Table I)
#   taskpose-evaluate task=ik              # the IK approach experiment
# A task without an experiment file is refused with a one-line message.
defaults:
  - task: grasp
  - optional experiment: ${task}
  - override hydra/job_logging: stdout
  - _self_
hydra:
  output_subdir: null
  job:
    chdir: false
  run:
    dir: .
