"""The numbers Cui et al. (ICRA 2019) published, transcribed from the paper's Tables I and II
(``../shared/paper``), for side-by-side columns in reports. Metres; their data is 7.8M samples of
Uber ATG driving logs (Pittsburgh, Phoenix), not ours.

``TABLE1[label]`` = displacement, along-track, cross-track × (@1s, @6s, average).
``TABLE2[label]`` = displacement @6s for (left turn, straight, right turn).
Keys are the row labels of ``conf/method/*.yaml``.
"""

TABLE1 = {
    "UKF": ((0.54, 10.58, 3.99), (0.41, 7.88, 2.94), (0.26, 5.05, 1.94)),
    "STP": ((0.34, 4.14, 1.54), (0.30, 3.91, 1.45), (0.11, 0.72, 0.30)),
    "ME M=2": ((0.34, 4.17, 1.55), (0.30, 3.93, 1.45), (0.11, 0.74, 0.30)),
    "ME M=3": ((0.34, 4.13, 1.54), (0.30, 3.90, 1.44), (0.11, 0.72, 0.30)),
    "ME M=4": ((0.34, 4.13, 1.54), (0.30, 3.89, 1.44), (0.11, 0.73, 0.30)),
    "MDN M=2": ((0.37, 4.18, 1.58), (0.33, 3.86, 1.46), (0.10, 0.61, 0.27)),
    "MDN M=3": ((0.27, 3.31, 1.26), (0.22, 2.95, 1.12), (0.09, 0.60, 0.26)),
    "MDN M=4": ((0.27, 2.91, 1.18), (0.21, 2.55, 1.05), (0.09, 0.59, 0.26)),
    "MTP-disp M=2": ((0.25, 2.72, 1.07), (0.20, 2.49, 0.97), (0.09, 0.49, 0.23)),
    "MTP-disp M=3": ((0.23, 2.31, 0.94), (0.17, 2.05, 0.82), (0.09, 0.46, 0.23)),
    "MTP-disp M=4": ((0.24, 2.51, 1.00), (0.18, 2.23, 0.88), (0.09, 0.51, 0.24)),
    "MTP-angle M=2": ((0.26, 2.80, 1.10), (0.21, 2.56, 1.00), (0.09, 0.51, 0.24)),
    "MTP-angle M=3": ((0.23, 2.33, 0.95), (0.17, 2.08, 0.84), (0.09, 0.46, 0.23)),
    "MTP-angle M=4": ((0.25, 2.57, 1.03), (0.19, 2.29, 0.91), (0.09, 0.51, 0.24)),
}

TABLE2 = {
    "MTP-disp M=2": (4.48, 2.59, 5.64),
    "MTP-disp M=3": (4.18, 2.18, 5.42),
    "MTP-disp M=4": (4.51, 2.37, 5.47),
    "MTP-angle M=2": (4.65, 2.67, 5.66),
    "MTP-angle M=3": (4.10, 2.21, 5.17),
    "MTP-angle M=4": (4.91, 2.43, 5.52),
}

# "95% of the test cases are actors going roughly straight, with the remainder evenly split between turns"
TEST_SHARE_STRAIGHT = 0.95
