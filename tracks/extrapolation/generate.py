import math
def curve(d, R, ang, Lc):
    th = Lc/(2*R)
    arc = math.radians(ang) - 2*th
    assert arc > 0, (R, ang, Lc)
    return [("clothoid", dict(length_m=Lc, direction=d, to_radius_m=R)),
            ("arc", dict(radius_m=R, direction=d, angle_deg=round(math.degrees(arc), 4))),
            ("clothoid", dict(length_m=Lc, direction=d, from_radius_m=R))]
def S(l): return [("straight", dict(length_m=l))]
def length(els):
    t=0
    for k,e in els:
        if k=="arc": t += math.radians(e["angle_deg"])*e["radius_m"]
        else: t += e["length_m"]
    return t
def emit(name, desc, els, target):
    L = length(els)
    fill = round(target - L, 3)
    assert fill > 20, (name, fill)
    els = els + S(fill)
    out = [f'# {desc}', f'name = "{name}"', f'description = "{desc}"', '', '[road]', 'lane_width_m = 3.5', 'road_width_m = 7.6', '',
           '[markings]', 'line_width_m = 0.15', 'dash_m = 3.0', 'gap_m = 6.0', '', '[start]', 'x_m = 0.0', 'y_m = 0.0', 'heading_deg = 0.0']
    for k,e in els:
        out += ['', '[[element]]', f'type = "{k}"']
        for kk,v in e.items():
            out.append(f'{kk} = "{v}"' if isinstance(v,str) else f'{kk} = {float(v)}')
    open(f"{name}.toml","w").write("\n".join(out)+"\n")
    print(name, round(length(els),3))

t1 = (S(150) + curve("left",120,40,25) + S(100) + curve("right",80,60,25) + S(120) + curve("right",150,30,20)
      + S(80) + curve("left",60,70,25) + S(140) + curve("left",100,45,25) + S(100) + curve("right",70,80,25)
      + S(90) + curve("left",90,50,25))
emit("train1", "Training track 1: long, gentle, mixed left and right curves (radius 60-150 m)", t1, 1925)
t2 = (S(120) + curve("right",60,55,20) + S(80) + curve("left",50,75,20) + S(110) + curve("left",110,35,20)
      + S(70) + curve("right",45,85,20) + S(90) + curve("right",90,40,20) + S(60) + curve("left",55,70,20))
emit("train2", "Training track 2: shorter, tighter curves than track 1 (radius 45-110 m), both directions", t2, 1448)
te = (S(178) + curve("right",22,95,15) + S(40) + curve("left",35,80,15) + curve("right",40,70,15) + S(90)
      + curve("left",28,90,15) + S(60) + curve("right",30,75,15) + curve("left",45,60,15) + S(110)
      + curve("right",26,85,15) + S(50) + curve("left",38,65,15) + S(80) + curve("right",50,45,15) + S(60)
      + curve("left",32,70,15))
emit("test", "Test track: sharp right turn at about 204 m, then tighter curves and S-bends (radius 22-50 m); never used for data", te, 1939)
