"""What reading a lanelet2 map safely costs, per map of the INTERACTION sample (../shared/data/interaction).

    python benchmarks/map_reading.py [--repeats 5]

For each map, the median over ``--repeats`` of: the reference check alone
(:func:`mtp.data.sources.lanelet2_map.check_osm`, the standard library's XML parser), lanelet2 loading the
map and building its routing graph in this process (what the reader did before: a damaged map could end
the process), and the reader as it is (:func:`~mtp.data.sources.lanelet2_map.read_lanelet2`: the check,
then lanelet2 in a child process, its primitives back as JSON). Prints a table (milliseconds).
"""
import argparse
import statistics
import time

from mtp.cli import sample_data_dir


def in_process(path: str) -> int:
    import lanelet2
    from lanelet2.io import Origin
    from lanelet2.projection import UtmProjector

    lmap, _ = lanelet2.io.loadRobust(path, UtmProjector(Origin(0, 0)))
    rules = lanelet2.traffic_rules.create(lanelet2.traffic_rules.Locations.Germany,
                                          lanelet2.traffic_rules.Participants.Vehicle)
    graph = lanelet2.routing.RoutingGraph(lmap, rules)
    return sum(len(graph.following(ll)) + len(list(ll.centerline)) for ll in lmap.laneletLayer)


def timed(fn, repeats: int) -> float:
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return 1000 * statistics.median(out)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()
    from mtp.data.sources.lanelet2_map import check_osm, read_lanelet2

    maps = sorted((sample_data_dir() / "interaction" / "maps").glob("*.osm"))
    print("| map | KiB | check (ms) | lanelet2 in process (ms) | check + child (ms) | child / in process |")
    print("|---|---:|---:|---:|---:|---:|")
    rows = []
    for m in maps:
        in_process(str(m))                                        # warm-up: imports, file cache
        row = (timed(lambda: check_osm(m), a.repeats), timed(lambda: in_process(str(m)), a.repeats),
               timed(lambda: read_lanelet2(m), a.repeats))
        rows.append(row)
        print(f"| {m.stem} | {m.stat().st_size / 1024:.0f} | {row[0]:.1f} | {row[1]:.1f} | {row[2]:.1f} | "
              f"{row[2] / row[1]:.1f}x |")
    mean = [statistics.mean(r[i] for r in rows) for i in range(3)]
    print(f"| mean of {len(rows)} | | {mean[0]:.1f} | {mean[1]:.1f} | {mean[2]:.1f} | {mean[2] / mean[1]:.1f}x |")


if __name__ == "__main__":
    main()
