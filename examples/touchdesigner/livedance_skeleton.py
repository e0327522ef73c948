# TouchDesigner Script SOP callbacks: draw the livedance skeleton from an OSC In CHOP
# receiving the `td` profile. Set OSC_CHOP to the path of that CHOP, and DANCERS to the
# crew's size ([crew] dancers; 1 for a solo show): every dancer is drawn (docs/crew.md).
OSC_CHOP = "oscin1"
DANCERS = 1

JOINTS = ["pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
          "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
          "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
          "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand"]
PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]


def onCook(scriptOp):  # noqa: N802, N803 - TouchDesigner's callback names
    scriptOp.clear()
    chop = op(OSC_CHOP)  # noqa: F821 - `op` is TouchDesigner's global
    for k in range(1, DANCERS + 1):
        points = []
        for name in JOINTS:
            def ch(axis, name=name, k=k):
                c = chop.chan(f"livedance/p{k}/{name}:{axis}")
                return c.eval() if c is not None else 0.0
            p = scriptOp.appendPoint()
            p.P = (ch("tx"), ch("ty"), ch("tz"))
            points.append(p)
        for j, parent in enumerate(PARENTS):
            if parent >= 0:
                poly = scriptOp.appendPoly(2, closed=False, addPoints=False)
                poly[0].point = points[parent]
                poly[1].point = points[j]
