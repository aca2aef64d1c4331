# Generates train1.toml, train2.toml and test.toml (run from this folder: python3 generate.py).
#
# Design (issue 9; the thesis, sections 3.2.1 and 4.2):
# - lengths as in the thesis: 1925 m, 1448 m, 1939 m;
# - every curve of the test track has a counterpart on a training track that turns the
#   same way with a radius within 15 % (phase two "recorded data from environments in the
#   training tracks that were very similar to failing environments in the test track");
# - the test track stays the harder one: a sharp right near 204 m, more turning per metre,
#   curves in tight sequences and S-bends that no training track repeats, and difficult
#   parts spread over the whole route, the last 700 m included (the thesis's test runs
#   failed at 204, 503, 621, 1,260, 1,456-1,473, 1,553 and 1,888 m);
# - train1 (the base demonstrations' track) has its first tight curve near 300 m and
#   train2 hard spots near 400 m and 850 m, where the thesis's models failed on them.
# tracks/extrapolation/ keeps the earlier tracks, whose test curves are up to twice as
# sharp as anything on the training tracks.
import math


def curve(d, R, ang, Lc=15):
    th = Lc / (2 * R)
    arc = math.radians(ang) - 2 * th
    assert arc > 0, (R, ang, Lc)
    return [("clothoid", dict(length_m=Lc, direction=d, to_radius_m=R)),
            ("arc", dict(radius_m=R, direction=d, angle_deg=round(math.degrees(arc), 4))),
            ("clothoid", dict(length_m=Lc, direction=d, from_radius_m=R))]


def S(l):
    return [("straight", dict(length_m=l))]


def length(els):
    t = 0
    for k, e in els:
        t += math.radians(e["angle_deg"]) * e["radius_m"] if k == "arc" else e["length_m"]
    return t


def emit(name, desc, els, target):
    fill = round(target - length(els), 3)
    assert fill > 20, (name, fill)
    els = els + S(fill)
    out = [f'# {desc}', f'name = "{name}"', f'description = "{desc}"', '', '[road]',
           'lane_width_m = 3.5', 'road_width_m = 7.6', '', '[markings]', 'line_width_m = 0.15',
           'dash_m = 3.0', 'gap_m = 6.0', '', '[start]', 'x_m = 0.0', 'y_m = 0.0', 'heading_deg = 0.0']
    for k, e in els:
        out += ['', '[[element]]', f'type = "{k}"']
        for kk, v in e.items():
            out.append(f'{kk} = "{v}"' if isinstance(v, str) else f'{kk} = {float(v)}')
    open(f"{name}.toml", "w").write("\n".join(out) + "\n")
    s, curves = 0.0, []
    for k, e in els:
        if k == "clothoid" and "to_radius_m" in e:
            curves.append((round(s), e["direction"][0].upper(), e["to_radius_m"]))
        s += math.radians(e["angle_deg"]) * e["radius_m"] if k == "arc" else e["length_m"]
    print(name, round(length(els), 3), curves)


t1 = (S(150) + curve("left", 60, 40, 20) + S(70) + curve("right", 24, 80) + S(100)
      + curve("left", 31, 75) + curve("right", 36, 60) + S(90) + curve("left", 41, 65) + S(120)
      + curve("right", 48, 50) + S(110) + curve("left", 80, 45, 20) + S(100)
      + curve("right", 31, 70) + S(120) + curve("left", 27, 80) + S(150)
      + curve("right", 100, 40, 20) + S(120) + curve("left", 70, 50, 20))
emit("train1", "Training track 1: long, mixed curves of both directions, gentle and tight "
     "(radius 24-100 m), one S-bend", t1, 1925)
t2 = (S(120) + curve("right", 40, 60) + S(90) + curve("left", 36, 70) + S(40)
      + curve("right", 27, 85) + S(100) + curve("left", 60, 45, 20) + S(110)
      + curve("right", 23, 90) + S(60) + curve("left", 31, 70) + curve("right", 48, 45) + S(90)
      + curve("left", 41, 60) + S(100) + curve("right", 36, 75) + S(80) + curve("left", 27, 70))
emit("train2", "Training track 2: shorter, tight curves of both directions (radius 23-60 m), "
     "one S-bend", t2, 1448)
te = (S(175) + curve("right", 22, 90) + S(60) + curve("left", 35, 60) + S(110)
      + curve("right", 30, 70) + curve("left", 32, 70) + S(30) + curve("right", 26, 80) + S(90)
      + curve("left", 45, 50) + S(120) + curve("right", 40, 55) + S(100) + curve("left", 28, 85)
      + S(60) + curve("right", 38, 60) + curve("left", 30, 75) + S(90) + curve("right", 50, 45)
      + S(20) + curve("left", 32, 80) + curve("right", 28, 70) + curve("left", 40, 60) + S(150)
      + curve("right", 35, 75) + S(40) + curve("left", 26, 80))
emit("test", "Test track: sharp right turn at about 204 m, then tight curves, S-bends and a "
     "three-curve sequence over the whole route (radius 22-50 m); never used for data", te, 1939)
