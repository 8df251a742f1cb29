# Table I / II of the CPU sweep with the spread over seeds: the rows whose order the paper's findings
# rest on (STP, ME-3, MDN-3, MTP-disp and MTP-angle at M = 2, 3, 4; the UKF, which has no seed, once
# per seed too so the table is complete), each for seeds 0, 1 and 2, in <row>-seed<k>/ folders;
# src/report.py shows each cell as mean ± std over the seeds. About 1.5 h per seed on a 2-core CPU;
# a re-launch skips finished runs and resumes an interrupted one, so it may span several launches.
#   python src/train.py -cd sweeps -cn table1_cpu_seeds
#   python src/report.py outputs/sweeps/table1_cpu_seeds
defaults:
  - table1_cpu
  - _self_

hydra:
  sweep:
    dir: ${paths.output_dir}/sweeps/table1_cpu_seeds
    subdir: ${hydra:runtime.choices.method}-seed${seed}
  sweeper:
    params:
      method: ukf,stp,me-3,mdn-3,mtp_disp-2,mtp_disp-3,mtp_disp-4,mtp_angle-2,mtp_angle-3,mtp_angle-4
      seed: 0,1,2
