"""Symbolic check of the coarse-mode normal form (needs sympy: pip install sympy). Prints c_1."""
import sympy as sp
w, D = sp.symbols('omega1sq D', positive=True)
Om = sp.sqrt(w*D)
Pic = 2*(w+D)
J = sp.Matrix([[-w, Pic], [-w/2, Pic/2 - D]])
print('trace', sp.simplify(J.trace()), 'det', sp.simplify(J.det()))
q = sp.Matrix([2*(w - sp.I*Om)/w, 1])
print('Jq - iOm q', sp.simplify(J*q - sp.I*Om*q))
# adjoint: J^T p = -i Om p
p = sp.Matrix(sp.symbols('p1 p2'))
sol = (J.T*p + sp.I*Om*p)
pv = sp.Matrix([sp.solve(sol[1], p[0])[0], 1]).subs(p[1], 1)
print('p (unnormalized)', sp.simplify(pv))
# normalize <p,q> = conj(p).q = 1
norm = sp.simplify((pv.conjugate().T*q)[0])
pv = pv/sp.conjugate(norm)
print('<p,q>=', sp.simplify((pv.conjugate().T*q)[0]))
# cubic form: f(x) = J x + N(x), N = (0, -m^2 (Pi m - w u)/2)
u, m = sp.symbols('u m')
N = sp.Matrix([0, -m**2*(Pic*m - w*u)/2])
# C(x,y,z) trilinear symmetric such that N(x) = C(x,x,x)/6
def C(x, y, z):
    s = sp.symbols('s1:4')
    arg = sp.Matrix(x)*s[0] + sp.Matrix(y)*s[1] + sp.Matrix(z)*s[2]
    Ns = N.subs({u: arg[0], m: arg[1]}, simultaneous=True)
    return sp.Matrix([sp.diff(Ns[i], s[0], s[1], s[2]) for i in range(2)])
qb = q.conjugate()
g21 = sp.simplify((pv.conjugate().T*C(q, q, qb))[0])
c1 = sp.simplify(g21/2)
mu = sp.symbols('mu', positive=True)
c1mu = sp.simplify(sp.expand_complex(c1.subs(D, mu*w)))
print('c1 =', c1mu)
re = sp.simplify(sp.re(c1mu)); im = sp.simplify(sp.im(c1mu))
print('Re c1 =', sp.factor(re)); print('Im c1 =', sp.factor(im))
# paper cubic: dA/dT = ... - A|A|^2 w (1+mu)(3mu + i sqrt(mu))/2
print('paper Re c1 =', -w*(1+mu)*3*mu/2)
# linear: Re lambda derivative wrt Pi at Pic
Pi = sp.symbols('Pi')
Jp = sp.Matrix([[-w, Pi], [-w/2, Pi/2 - D]])
lam = sp.symbols('lam')
roots = sp.solve(sp.det(Jp - lam*sp.eye(2)), lam)
print('roots', roots)
# check with amplitude of m: m = z q_m + cc = 2 Re z
