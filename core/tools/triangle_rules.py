"""Refines Dunavant's (1985) fully symmetric triangle rules to 50 digits by Gauss-Newton on the
moment equations (starting from his 15-digit tables), checks that every point is inside the
triangle with a positive weight, and prints the rules, rounded to the nearest f64, as the
`SymmetricRule` entries of core/src/triangle_rules.rs (weights per point, summing to 1).

    python3 core/tools/triangle_rules.py > rules.rs   # needs mpmath; a summary goes to stderr
"""
import sys
from mpmath import mp, mpf, factorial, matrix, nstr

mp.dps = 50

# degree: (centroid weight or None, [(a, w) S21 orbits], [(a, b, w) S111 orbits]); w per point, as Dunavant lists them.
START = {
    1: (1.0, [], []),
    2: (None, [(1/6, 1/3)], []),
    4: (None, [(0.445948490915965, 0.223381589678011), (0.091576213509771, 0.109951743655322)], []),
    5: (0.225, [(0.470142064105115, 0.132394152788506), (0.101286507323456, 0.125939180544827)], []),
    6: (None, [(0.249286745170910, 0.116786275726379), (0.063089014491502, 0.050844906370207)],
        [(0.053145049844817, 0.310352451033784, 0.082851075618374)]),
    8: (0.144315607677787, [(0.459292588292723, 0.095091634267285), (0.170569307751760, 0.103217370534718),
                            (0.050547228317031, 0.032458497623198)],
        [(0.008394777409958, 0.263112829634638, 0.027230314174435)]),
    9: (0.097135796282799, [(0.489682519198738, 0.031334700227139), (0.437089591492937, 0.077827541004774),
                            (0.188203535619033, 0.079647738927210), (0.044729513394453, 0.025577675658698)],
        [(0.036838412054736, 0.221962989160766, 0.043283539377289)]),
    10: (0.090817990382754, [(0.485577633383657, 0.036725957756467), (0.109481575485037, 0.045321059435528)],
         [(0.141707219414880, 0.307939838764121, 0.072757916845420),
          (0.025003534762686, 0.246672560639903, 0.028327242531057),
          (0.009540815400299, 0.066803251012200, 0.009421666963733)]),
}

def unpack(deg, v):
    c, s21, s111 = START[deg]
    k = 0
    out_c = None
    if c is not None:
        out_c = v[k]; k += 1
    o21 = []
    for _ in s21:
        o21.append((v[k], v[k + 1])); k += 2
    o111 = []
    for _ in s111:
        o111.append((v[k], v[k + 1], v[k + 2])); k += 3
    return out_c, o21, o111

def points(deg, v):
    c, o21, o111 = unpack(deg, v)
    pts = []
    if c is not None:
        t = mpf(1) / 3
        pts.append((t, t, c))
    for a, w in o21:
        b = 1 - 2 * a
        for (x, y) in [(a, a), (a, b), (b, a)]:
            pts.append((x, y, w / 3))
    for a, b, w in o111:
        cc = 1 - a - b
        for (x, y) in [(a, b), (b, a), (a, cc), (cc, a), (b, cc), (cc, b)]:
            pts.append((x, y, w / 6))
    return pts

def residual(deg, v):
    r = []
    for i in range(deg + 1):
        for j in range(deg + 1 - i):
            exact = 2 * factorial(i) * factorial(j) / factorial(i + j + 2)
            r.append(sum(w * x**i * y**j for x, y, w in points(deg, v)) - exact)
    return r

def flat(deg):
    c, s21, s111 = START[deg]
    v = []
    if c is not None:
        v.append(mpf(c))
    for a, w in s21:
        v += [mpf(a), 3 * mpf(w)]
    for a, b, w in s111:
        v += [mpf(a), mpf(b), 6 * mpf(w)]
    return v

for deg in sorted(START):
    v = flat(deg)
    for it in range(30):
        r = residual(deg, v)
        h = mpf(10) ** -30
        J = matrix(len(r), len(v))
        for k in range(len(v)):
            vp = list(v); vp[k] += h
            rp = residual(deg, vp)
            for e in range(len(r)):
                J[e, k] = (rp[e] - r[e]) / h
        dx = mp.lu_solve(J.T * J, J.T * matrix([-x for x in r]))
        v = [v[k] + dx[k] for k in range(len(v))]
        if max(abs(x) for x in r) < mpf(10) ** -45:
            break
    res = max(abs(x) for x in residual(deg, v))
    c, o21, o111 = unpack(deg, v)
    pts = points(deg, v)
    ok = all(w > 0 and x > 0 and y > 0 and 1 - x - y > 0 for x, y, w in pts)
    print(f"// degree {deg}: {len(pts)} points, residual {nstr(res, 3)}, inside and positive: {ok}", file=sys.stderr)
    f = lambda x: repr(float(x))
    print(f"    // Degree {deg}, {len(pts)} points.")
    print("    SymmetricRule {")
    print(f"        degree: {deg},")
    print(f"        centroid: {f(c) if c is not None else '0.0'},")
    print("        s21: &[" + ", ".join(f"({f(a)}, {f(w / 3)})" for a, w in o21) + "],")
    print("        s111: &[" + ", ".join(f"({f(a)}, {f(b)}, {f(w / 6)})" for a, b, w in o111) + "],")
    print("    },")
