"""The visual front end: OpenCV ORB features, brute-force Hamming matching with a ratio
test, and a RANSAC homography (the floor is a plane) against a keyframe and, when that
fails, against the previous frame.  docs/vision.md states the rules; in short:

- a model is *accepted* when RANSAC finds one with at least ``min_inliers`` inliers and it
  is a plausible camera motion over a plane (det of its 2 x 2 block in [1/4, 4], perspective
  terms under 0.01 / px after normalising H[2, 2] = 1);
- a frame is *tracked* when the model to the keyframe is accepted, or else the model to the
  previous frame (which is then chained to the keyframe); otherwise it is **lost**;
- the keyframe is replaced by the current frame when the keyframe model has fewer than
  ``keyframe_inliers`` inliers or was not the one accepted, so slow drift does not pile up
  frame by frame while the view still overlaps the keyframe;
- after a lost frame the front end **re-initialises**: the next frame with at least
  ``min_inliers`` features becomes the keyframe (that frame has no motion measured: it counts
  as lost, the next one tracks against it).  The very first frame initialises and is not
  lost; until one has enough features every frame is lost.

``track`` returns a ``Track`` per frame; H maps keyframe pixels to current pixels.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

_EMPTY = np.zeros((0, 2), dtype=np.float32)


class Track(NamedTuple):
    """What the front end measured on one frame (pixels: x right, y down, origin top left)."""

    features: int  # ORB keypoints detected
    matches: int  # matches that passed the ratio test (to the frame the model used)
    inliers: int  # RANSAC inliers of the accepted model (0: none accepted)
    reproj_px: float  # mean reprojection error of the inliers, px (NaN: none)
    lost: bool  # no accepted model (or a re-initialisation frame)
    reinit: bool  # this frame became the keyframe after a loss (or is the first frame)
    via: int  # 0 none, 1 keyframe model, 2 previous-frame model chained to the keyframe
    H: np.ndarray | None  # (3, 3) keyframe pixels -> this frame's, None when lost
    new_keyframe: bool  # this frame is the keyframe from the next frame on
    keypoints: np.ndarray  # (features, 2) float32
    inlier_points: np.ndarray  # (inliers, 2) float32, in this frame


def plausible(H: np.ndarray) -> bool:
    """A homography a camera over a plane can make between two nearby views."""
    if H is None or not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12:
        return False
    Hn = H / H[2, 2]
    det = Hn[0, 0] * Hn[1, 1] - Hn[0, 1] * Hn[1, 0]
    return 0.25 <= det <= 4.0 and abs(Hn[2, 0]) < 0.01 and abs(Hn[2, 1]) < 0.01


class FrontEnd:
    """ORB + matching + RANSAC homography with a keyframe; one per run (holds its state)."""

    def __init__(self, cfg) -> None:
        self.cfg = cfg
        # Small images (the Mambo's 160 x 120): border and patch 15 px, 4 pyramid levels,
        # so that most of the image can hold keypoints (ORB's default 31 px border would
        # leave 98 x 58 of 160 x 120).
        self.orb = cv2.ORB_create(  # type: ignore[attr-defined]  # not in cv2's stubs
            nfeatures=cfg.features,
            scaleFactor=1.2,
            nlevels=4,
            edgeThreshold=15,
            firstLevel=0,
            WTA_K=2,
            scoreType=cv2.ORB_HARRIS_SCORE,
            patchSize=15,
            fastThreshold=cfg.fast_threshold,
        )
        self.matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
        self.kf: tuple | None = None  # (keypoint xy (n, 2), descriptors)
        self.prev: tuple | None = None  # (xy, descriptors, H keyframe -> prev)
        self.started = False  # a first keyframe was taken

    def _model(self, ref, xy, des):
        """(H ref -> current, matches, inliers, reproj, inlier points) or H None."""
        ref_xy, ref_des = ref[0], ref[1]
        if ref_des is None or des is None or len(ref_des) < 2 or len(des) < 2:
            return None, 0, 0, float("nan"), _EMPTY
        pairs = self.matcher.knnMatch(ref_des, des, k=2)
        ratio = self.cfg.match_ratio
        q, t = [], []
        for p in pairs:
            if len(p) == 2 and p[0].distance < ratio * p[1].distance:
                q.append(p[0].queryIdx)
                t.append(p[0].trainIdx)
        nm = len(q)
        if nm < max(4, self.cfg.min_inliers):
            return None, nm, 0, float("nan"), _EMPTY
        src, dst = ref_xy[q], xy[t]
        H, mask = cv2.findHomography(src, dst, cv2.RANSAC, self.cfg.ransac_px)
        if H is None or mask is None:
            return None, nm, 0, float("nan"), _EMPTY
        keep = mask.ravel().astype(bool)
        ni = int(np.count_nonzero(keep))
        proj = cv2.perspectiveTransform(src[keep].reshape(-1, 1, 2), H).reshape(-1, 2)
        err = float(np.mean(np.linalg.norm(proj - dst[keep], axis=1))) if ni else float("nan")
        if ni < self.cfg.min_inliers or not plausible(H):
            return None, nm, ni, err, dst[keep]
        return H / H[2, 2], nm, ni, err, dst[keep]

    def track(self, grey: np.ndarray) -> Track:
        kps, des = self.orb.detectAndCompute(grey, None)
        convert = cv2.KeyPoint_convert  # type: ignore[attr-defined]  # not in cv2's stubs
        xy = convert(kps).reshape(-1, 2) if kps else _EMPTY
        nf = len(kps)
        if self.kf is None:  # first frame, or re-initialisation after a loss
            if nf >= self.cfg.min_inliers:
                self.kf = (xy, des)
                self.prev = (xy, des, np.eye(3))
                lost = self.started  # the first frame initialises; a later one re-initialises
                self.started = True
                return Track(nf, 0, 0, float("nan"), lost, True, 0, np.eye(3), True, xy, _EMPTY)
            self.prev = None
            return Track(nf, 0, 0, float("nan"), True, False, 0, None, False, xy, _EMPTY)
        H, nm, ni, err, pts = self._model(self.kf, xy, des)
        via, new_kf = 1, False
        if H is not None:
            new_kf = ni < self.cfg.keyframe_inliers
        else:
            kf_stats = (nm, ni, err, pts)
            same = self.prev is not None and self.prev[0] is self.kf[0]
            if self.prev is not None and not same:
                Hp, nm, ni, err, pts = self._model(self.prev, xy, des)
                if Hp is not None:
                    H = Hp @ self.prev[2]
                    H = H / H[2, 2]
                    via, new_kf = 2, True
            if H is None:
                if same:
                    nm, ni, err, pts = kf_stats
                self.kf, self.prev = None, None
                # inliers 0: no model was accepted (``pts`` still shows what RANSAC kept)
                return Track(nf, nm, 0, err, True, False, 0, None, False, xy, pts)
        if new_kf:
            self.kf = (xy, des)
            self.prev = (xy, des, np.eye(3))
        else:
            self.prev = (xy, des, H)
        return Track(nf, nm, ni, err, False, False, via, H, new_kf, xy, pts)
