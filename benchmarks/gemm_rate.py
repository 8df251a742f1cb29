"""How fast this machine multiplies: fp32 GEMM GFLOP/s at 1024x1024 with all of torch's threads, the
number docs name beside a timing (VMs of one CPU kind differ by up to 3x).

    python benchmarks/gemm_rate.py [--n 1024] [--repeats 50]
"""
import argparse
import time

import torch

from mtp.hardware import describe_cpu


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=1024)
    p.add_argument("--repeats", type=int, default=50)
    a = p.parse_args()
    x, y = torch.randn(a.n, a.n), torch.randn(a.n, a.n)
    for _ in range(3):
        x @ y
    start = time.perf_counter()
    for _ in range(a.repeats):
        x @ y
    seconds = time.perf_counter() - start
    print(f"fp32 GEMM {a.n}x{a.n}: {2 * a.n ** 3 * a.repeats / seconds / 1e9:.0f} GFLOP/s, {torch.get_num_threads()} "
          f"threads, {describe_cpu()}")


if __name__ == "__main__":
    main()
