"""Layout [px], colours (BGR) and fonts of the report picture: every plot element has its
own colour, so that a test can find its pixels."""
from __future__ import annotations

import cv2

#: (width, height) of the picture [px].
IMAGE_SIZE = (1600, 1000)
# Layout [px]: panels as (x0, y0, x1, y1).
#: The trajectory plot (its frame).
TRAJECTORY_PANEL = (30, 100, 885, 970)
#: The plot areas of the x, y and θ residual histograms (axes included, labels outside).
HISTOGRAM_PANELS = ((975, 160, 1575, 268), (975, 326, 1575, 434), (975, 492, 1575, 600))
RIGHT_X = 925
#: The parameter table and the lines below it (samples, noise, time offset, observability).
TABLE_PANEL = (RIGHT_X, 646, 1575, 990)
#: Margin [px] that text keeps from the picture's edges.
TEXT_MARGIN = 4

# Colours, BGR. Every plot element has its own, so that a test can find its pixels.
BACKGROUND = (255, 255, 255)
TEXT_COLOR = (40, 40, 40)
MUTED_TEXT_COLOR = (110, 110, 110)
AXIS_COLOR = (90, 90, 90)
GRID_COLOR = (232, 232, 232)
FRAME_COLOR = (200, 200, 200)
ROW_SHADE_COLOR = (246, 246, 246)
#: The laser trajectory from scan matching (green, drawn wide underneath).
LASER_COLOR = (60, 170, 40)
#: Odometry before calibration (orange).
BEFORE_COLOR = (20, 130, 250)
#: Odometry after calibration (dark blue, drawn narrow on top of the laser's).
AFTER_COLOR = (170, 60, 20)
#: Histogram bars of the inlier residuals (light steel blue).
HIST_INLIER_COLOR = (205, 170, 125)
#: Histogram bars of the outlier residuals, and outlier marks on the laser trajectory (red).
HIST_OUTLIER_COLOR = (45, 40, 215)
#: The Gaussian of the estimated scan-matching noise over the histograms.
NOISE_CURVE_COLOR = (60, 60, 60)
#: Chain-break marks on the laser trajectory.
BREAK_COLOR = (150, 60, 150)

FONT = cv2.FONT_HERSHEY_SIMPLEX
TITLE_FONT = cv2.FONT_HERSHEY_DUPLEX
AA = cv2.LINE_AA
#: Text is shrunk to fit its room down to this font scale, then shortened with '…'.
MIN_TEXT_SCALE = 0.34
#: Font scales tried, largest first, for the lines below the table: the first at which all of
#: them fit the panel is used (they are never cut).
PARAGRAPH_SCALES = (0.45, 0.42, 0.39, 0.36, MIN_TEXT_SCALE)
#: Line pitch of those lines, in font units (Hershey: capitals 21, descenders 7 units).
PARAGRAPH_LINE_UNITS = 40
#: Drawn with this many fractional bits, so that lines are placed to 1/16 px.
SHIFT = 4
