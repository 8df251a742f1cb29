run:
  dir: ${paths.output_dir}/${hydra:job.name}/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: ${paths.output_dir}/${hydra:job.name}-multirun/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra:job.num}
job:
  chdir: false
