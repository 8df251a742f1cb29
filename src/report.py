"""Tables I and II (Markdown + LaTeX, the paper's numbers beside ours) and the paper's figures from a
sweep folder: python src/report.py outputs/sweeps/table1_cpu [--out docs/results] [--no-figures]
[--into docs/RESULTS.md]"""
import argparse
import logging

from mtp.cli import clear_errors


@clear_errors
def main() -> None:
    from mtp.reporting.report import write_report

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("sweep_dir", help="a folder of runs, each with a metrics.json (e.g. outputs/sweeps/table1_cpu)")
    p.add_argument("--out", help="where to write report.md, table1.tex, table2.tex and the figures "
                                 "(default: the sweep folder)")
    p.add_argument("--no-figures", action="store_true", help="tables only (figures run the checkpoints)")
    p.add_argument("--into", help="a Markdown file (e.g. docs/RESULTS.md) whose <!-- report:NAME --> ... "
                                  "<!-- /report:NAME --> blocks (NAME: summary, table1, table2, findings) get the "
                                  "report's text, unedited")
    a = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    path = write_report(a.sweep_dir, a.out, figures=not a.no_figures, into=a.into)
    print(path.read_text())
    print(f"\nwritten: {path}")


if __name__ == "__main__":
    main()
