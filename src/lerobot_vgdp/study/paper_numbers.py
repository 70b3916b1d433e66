"""The paper's own numbers (success as fractions), one place for every table that quotes them.

From ``shared/seed/vgdp-paper.txt`` as printed; the columns kept are those this project implements, named by the
``paper row`` of its policies (the paper's ``RGB_resnet18`` encoder is DP: every baseline there shares the
diffusion head).
"""

# The paper's Table V (close_box, success as fractions): row → {(level, split): success}.
PAPER_TABLE_V = {
    "VGDP": (1.00, 0.97, 0.94, 0.95, 0.95, 0.95),
    "w/o Residual": (0.76, 0.82, 0.52, 0.52, 0.94, 0.86),
    "w/o Dropout": (0.86, 0.80, 0.70, 0.67, 0.95, 0.93),
    "attention→concat": (0.80, 0.76, 0.87, 0.86, 0.69, 0.66),
    "attention→early fusion": (0.00, 0.00, 0.00, 0.00, 0.46, 0.40),
    "DP (RGB-only)": (0.81, 0.52, 0.40, 0.20, 0.42, 0.32),
    "DP3 (PC-only)": (0.82, 0.60, 0.73, 0.77, 0.82, 0.38),
}
PAPER_COLUMNS = [(level, split) for level in (0, 1, 2) for split in ("iid", "ood")]
PAPER_TASK = "close_box"

# Table II: success (fraction) per task, averaged over its three randomization levels.
PAPER_TABLE_II = {
    "CloseBox": {"VGDP": 0.96, "DP (RGB-only)": 0.35, "DP3 (PC-only)": 0.58},
    "StackCube": {"VGDP": 0.03, "DP (RGB-only)": 0.10, "DP3 (PC-only)": 0.00},
    "AlphabetSoup": {"VGDP": 0.79, "DP (RGB-only)": 0.22, "DP3 (PC-only)": 0.00},
    "Butter": {"VGDP": 0.88, "DP (RGB-only)": 0.72, "DP3 (PC-only)": 0.00},
    "OrangeJuice": {"VGDP": 0.53, "DP (RGB-only)": 0.17, "DP3 (PC-only)": 0.07},
    "Tomato": {"VGDP": 0.72, "DP (RGB-only)": 0.08, "DP3 (PC-only)": 0.00},
}
# Table III: success (fraction) per level, averaged over the six tasks.
PAPER_TABLE_III = {
    0: {"VGDP": 0.68, "DP (RGB-only)": 0.46, "DP3 (PC-only)": 0.12},
    1: {"VGDP": 0.64, "DP (RGB-only)": 0.17, "DP3 (PC-only)": 0.13},
    2: {"VGDP": 0.64, "DP (RGB-only)": 0.19, "DP3 (PC-only)": 0.08},
}
# Table VI (real robot, real depth): success (fraction) of the tasks where DP3 fails on its noisy clouds.
PAPER_TABLE_VI = {
    "Pick Butter": {"VGDP": 1.00, "DP (RGB-only)": 0.84, "DP3 (PC-only)": 0.12},
    "Fetch Bottle": {"VGDP": 0.2238, "DP (RGB-only)": 0.18, "DP3 (PC-only)": 0.014},
}
# Our task → the paper's tasks whose difficulty it reproduces (press_red_button: targets only appearance tells apart).
PAPER_ANALOGUES = {
    "close_box": ("CloseBox",),
    "stack_cube": ("StackCube",),
    "press_red_button": ("AlphabetSoup", "Butter", "Tomato"),
}
