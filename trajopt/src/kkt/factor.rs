//! Factorization and solve: the fronts children first, threshold pivoting
//! with delayed pivots, and the dense kernels of a front.

use super::{KktError, KktFactor, FRONT_FLOOR, FRONT_GROWTH, NONE, ZERO_PIVOT};

impl KktFactor {
    /// Factors the matrix with the given triplet values (in the order of the
    /// analysis) and threshold `u` (clamped to `[0, 0.5]`). Returns the
    /// number of negative eigenvalues.
    ///
    /// # Errors
    /// [`KktError::ValueCount`] for too few values, [`KktError::NotFinite`]
    /// for a NaN or infinite value, [`KktError::Singular`] when a pivot is
    /// zero to working precision, [`KktError::Interrupted`] past the
    /// deadline ([`crate::linsolve::LdlSolver::set_deadline`]; checked
    /// every few fronts), [`KktError::FrontGrowth`] when delayed pivots
    /// would grow a front past its bound ([`KktFactor::set_front_limit`]).
    pub fn factorize(&mut self, values: &[f64], u: f64) -> Result<usize, KktError> {
        self.factored = false;
        if values.len() < self.slot.len() {
            return Err(KktError::ValueCount {
                got: values.len(),
                expected: self.slot.len(),
            });
        }
        let u = if u.is_finite() {
            u.clamp(0.0, 0.5)
        } else {
            0.0
        };
        self.values.fill(0.0);
        let mut scale = 0.0f64;
        for (&s, &v) in self.slot.iter().zip(values) {
            if !v.is_finite() {
                return Err(KktError::NotFinite);
            }
            self.values[s] += v;
            scale = scale.max(v.abs());
        }
        let zero = ZERO_PIVOT * scale.max(f64::MIN_POSITIVE);
        if self.nodes.is_empty() {
            self.order_and_tree()?;
        }
        self.stack.clear();
        self.stack_val.clear();
        self.stack_idx.clear();
        self.delayed = 0;
        let limit = self.front_limit.unwrap_or_else(|| {
            let planned = self.nodes.iter().map(|n| n.end - n.first + n.rows.len());
            (FRONT_GROWTH * planned.max().unwrap_or(0)).max(FRONT_FLOOR)
        });
        let mut negative = 0;
        let mut rank = 0;
        for s in 0..self.nodes.len() {
            if s % 8 == 0
                && self
                    .deadline
                    .is_some_and(|d| std::time::Instant::now() >= d)
            {
                return Err(KktError::Interrupted);
            }
            let node = &self.nodes[s];
            let children = &self.stack[self.stack.len() - node.children..];
            let delayed_in: usize = children.iter().map(|c| c.3).sum();
            let front = delayed_in + node.end - node.first + node.rows.len();
            if front > limit {
                return Err(KktError::FrontGrowth { front, limit });
            }
            let (neg, piv) = self.factor_node(s, u, zero);
            negative += neg;
            rank += piv;
        }
        // A root eliminates all its rows unless they are zero to working
        // precision; those are the missing rank.
        if rank < self.n {
            return Err(KktError::Singular { rank, n: self.n });
        }
        self.factored = true;
        Ok(negative)
    }

    /// Assembles and partially factors front `s`; pushes its contribution
    /// block. Returns (negative eigenvalues, pivots) of its eliminated part.
    fn factor_node(&mut self, s: usize, u: f64, zero: f64) -> (usize, usize) {
        let node = &self.nodes[s];
        let nchild = node.children;
        let first_child = self.stack.len() - nchild;
        let children = &self.stack[first_child..];
        let ff = &mut self.factors[s];
        ff.index.clear();
        // Delayed rows of the children first, then the supernode's columns,
        // then the rows below.
        for &(_, io, _, nd, _) in children {
            ff.index.extend_from_slice(&self.stack_idx[io..io + nd]);
        }
        let delayed = ff.index.len();
        ff.index.extend(node.first..node.end);
        ff.index.extend_from_slice(&node.rows);
        let m = ff.index.len();
        let nfs = m - node.rows.len();
        // Only the lower triangle is read: zero just that.
        if self.front.len() < m * m {
            self.front.resize(m * m, 0.0);
        }
        let f = &mut self.front[..m * m];
        for j in 0..m {
            f[j + j * m..(j + 1) * m].fill(0.0);
        }
        for &(k, r, c) in &node.entries {
            f[delayed + r + (delayed + c) * m] += self.values[k];
        }
        let mut offset = 0;
        let map = &mut self.map;
        for &(vo, _, size, nd, child) in children {
            map.clear();
            map.extend(offset..offset + nd);
            map.extend(self.nodes[child].up.iter().map(|&p| delayed + p));
            offset += nd;
            let val = &self.stack_val[vo..vo + size * size];
            for (b, &pb) in map.iter().enumerate() {
                let src = &val[b + b * size..(b + 1) * size];
                let dst = &mut f[pb * m..(pb + 1) * m];
                for (&v, &pa) in src.iter().zip(&map[b..]) {
                    dst[pa] += v;
                }
            }
        }
        // Pop the children's blocks.
        if let Some(&(vo, io, _, _, _)) = children.first() {
            self.stack.truncate(first_child);
            self.stack_val.truncate(vo);
            self.stack_idx.truncate(io);
        }
        let root = node.rows.is_empty();
        let (neg, ne) = partial_factor(
            f,
            m,
            nfs,
            u,
            zero,
            root,
            &mut ff.index,
            &mut ff.pivots,
            &mut self.work,
            &mut self.wcb,
        );
        ff.eliminated = ne;
        self.delayed += nfs - ne;
        // Keep L (columns 0..ne, all rows) and push the contribution block.
        ff.l.clear();
        ff.l.extend_from_slice(&f[..ne * m]);
        let size = m - ne;
        if !root {
            let vo = self.stack_val.len();
            let io = self.stack_idx.len();
            for b in ne..m {
                self.stack_val.extend_from_slice(&f[ne + b * m..m + b * m]);
            }
            self.stack_idx.extend_from_slice(&ff.index[ne..]);
            self.stack.push((vo, io, size, nfs - ne, s));
        }
        (neg, ne)
    }

    /// Solves `K x = rhs` in place with the latest factor. Returns false if
    /// there is none or the length is wrong.
    pub fn solve(&mut self, rhs: &mut [f64]) -> bool {
        let (mut x, mut work) = (std::mem::take(&mut self.x), std::mem::take(&mut self.work));
        let ok = self.solve_in(rhs, &mut x, &mut work);
        (self.x, self.work) = (x, work);
        ok
    }

    /// [`KktFactor::solve`] without changing the factor: its workspace is
    /// allocated here, so that runs sharing one factor read-only (a book
    /// of solves ahead) each solve with it at once.
    pub fn solve_shared(&self, rhs: &mut [f64]) -> bool {
        self.solve_in(rhs, &mut Vec::new(), &mut Vec::new())
    }

    /// The solve, with workspace `x` (resized to the order) and `local`.
    fn solve_in(&self, rhs: &mut [f64], x: &mut Vec<f64>, local: &mut Vec<f64>) -> bool {
        if !self.factored || rhs.len() != self.n {
            return false;
        }
        x.resize(self.n, 0.0);
        for (new, &old) in self.order.iter().enumerate() {
            x[new] = rhs[old];
        }
        // Each front works on a gathered copy of its rows.
        // Forward: L y = b.
        for ff in &self.factors {
            let m = ff.index.len();
            local.clear();
            local.extend(ff.index.iter().map(|&g| x[g]));
            for &(c, size, _) in &ff.pivots {
                for q in c..c + size {
                    let xq = local[q];
                    if xq != 0.0 {
                        let col = &ff.l[q * m + c + size..(q + 1) * m];
                        for (y, &l) in local[c + size..].iter_mut().zip(col) {
                            *y -= l * xq;
                        }
                    }
                }
            }
            for (&g, &y) in ff.index.iter().zip(local.iter()) {
                x[g] = y;
            }
        }
        // D z = y.
        for ff in &self.factors {
            for &(c, size, inv) in &ff.pivots {
                if size == 1 {
                    x[ff.index[c]] *= inv[0];
                } else {
                    let (i0, i1) = (ff.index[c], ff.index[c + 1]);
                    let (y0, y1) = (x[i0], x[i1]);
                    x[i0] = inv[0] * y0 + inv[1] * y1;
                    x[i1] = inv[1] * y0 + inv[2] * y1;
                }
            }
        }
        // Backward: Lᵀ x = z.
        for ff in self.factors.iter().rev() {
            let m = ff.index.len();
            local.clear();
            local.extend(ff.index.iter().map(|&g| x[g]));
            for &(c, size, _) in ff.pivots.iter().rev() {
                for q in (c..c + size).rev() {
                    let col = &ff.l[q * m + c + size..(q + 1) * m];
                    let acc: f64 = col.iter().zip(&local[c + size..]).map(|(l, y)| l * y).sum();
                    local[q] -= acc;
                }
            }
            for (&g, &y) in ff.index[..ff.eliminated].iter().zip(local.iter()) {
                x[g] = y;
            }
        }
        for (new, &old) in self.order.iter().enumerate() {
            rhs[old] = x[new];
        }
        rhs.iter().all(|v| v.is_finite())
    }
}

/// Swaps rows and columns `p < q` of the symmetric front `f` (lower
/// triangle, column-major, order `m`), including the computed `L` columns
/// before `p`.
fn swap_sym(f: &mut [f64], m: usize, p: usize, q: usize, index: &mut [usize]) {
    if p == q {
        return;
    }
    for c in 0..p {
        f.swap(p + c * m, q + c * m);
    }
    f.swap(p + p * m, q + q * m);
    for i in p + 1..q {
        f.swap(i + p * m, q + i * m);
    }
    for i in q + 1..m {
        f.swap(i + p * m, i + q * m);
    }
    index.swap(p, q);
}

/// `|f(i, j)|` of the symmetric front (lower storage).
#[inline]
fn at(f: &[f64], m: usize, i: usize, j: usize) -> f64 {
    if i >= j {
        f[i + j * m]
    } else {
        f[j + i * m]
    }
}

/// Largest `|f(i, j)|` over rows `i ≥ k`, `i ∉ {j, skip}` (`skip` may be
/// `NONE`).
fn column_max(f: &[f64], m: usize, k: usize, j: usize, skip: usize) -> f64 {
    let mut best = 0.0f64;
    // Row j left of the diagonal (strided), then column j below it.
    for i in k..j {
        let v = f[j + i * m].abs();
        if i != skip && v > best {
            best = v;
        }
    }
    let below = &f[j + 1 + j * m..(j + 1) * m];
    let largest = |part: &[f64]| {
        part.iter()
            .fold(0.0f64, |a, &v| if v.abs() > a { v.abs() } else { a })
    };
    if skip > j && skip < m {
        let cut = skip - j - 1;
        best.max(largest(&below[..cut]))
            .max(largest(&below[cut + 1..]))
    } else {
        best.max(largest(below))
    }
}

/// Partially factors the first `nfs` (fully summed) rows of the front
/// with threshold pivoting; the rest of the front becomes the Schur
/// complement. At a root (`m == nfs`) every row is eliminated: when no
/// pivot passes the threshold, the largest available one is taken. Returns
/// (negative eigenvalues, pivots eliminated).
#[allow(clippy::too_many_arguments)]
fn partial_factor(
    f: &mut [f64],
    m: usize,
    nfs: usize,
    u: f64,
    zero: f64,
    root: bool,
    index: &mut [usize],
    pivots: &mut Vec<(usize, usize, [f64; 3])>,
    work: &mut Vec<f64>,
    w: &mut Vec<f64>,
) -> (usize, usize) {
    pivots.clear();
    w.clear();
    let mut k = 0;
    let mut negative = 0;
    while k < nfs {
        // Find a pivot among the fully summed rows k..nfs.
        let mut chosen: Option<(usize, usize)> = None; // (j, r) with r == NONE for 1×1
        for j in k..nfs {
            let cmax = column_max(f, m, k, j, NONE);
            let d = f[j + j * m];
            if d.abs() > zero && d.abs() >= u * cmax {
                chosen = Some((j, NONE));
                break;
            }
            // Best 2×2 partner among the fully summed rows.
            let mut r = NONE;
            let mut best = 0.0;
            for i in k..nfs {
                let v = at(f, m, i, j).abs();
                if i != j && v > best {
                    best = v;
                    r = i;
                }
            }
            if r == NONE {
                continue;
            }
            let (a, b, c) = (d, at(f, m, r, j), f[r + r * m]);
            let det = a * c - b * b;
            if det.abs() <= zero * best {
                continue;
            }
            let mj = column_max(f, m, k, j, r);
            let mr = column_max(f, m, k, r, j);
            let t1 = (c.abs() * mj + b.abs() * mr) / det.abs();
            let t2 = (b.abs() * mj + a.abs() * mr) / det.abs();
            if u * t1 <= 1.0 && u * t2 <= 1.0 {
                chosen = Some((j, r));
                break;
            }
        }
        if chosen.is_none() && root {
            chosen = best_pivot(f, m, k, nfs, zero);
        }
        let Some((j, r)) = chosen else {
            break;
        };
        if r == NONE {
            swap_sym(f, m, k, j, index);
            let d = f[k + k * m];
            if d < 0.0 {
                negative += 1;
            }
            eliminate1(f, m, k, nfs, d, work, w);
            pivots.push((k, 1, [1.0 / d, 0.0, 0.0]));
            k += 1;
        } else {
            let (lo, hi) = (j.min(r), j.max(r));
            swap_sym(f, m, k, lo, index);
            swap_sym(f, m, k + 1, hi, index);
            let (a, b, c) = (f[k + k * m], f[k + 1 + k * m], f[k + 1 + (k + 1) * m]);
            let det = a * c - b * b;
            if det < 0.0 {
                negative += 1;
            } else if a + c < 0.0 {
                negative += 2;
            }
            let inv = [c / det, -b / det, a / det];
            eliminate2(f, m, k, nfs, inv, work, w);
            pivots.push((k, 2, inv));
            k += 2;
        }
    }
    update_contribution(f, m, nfs, k, w);
    (negative, k)
}

/// The largest-magnitude 1×1 pivot, or the 2×2 pivot on the largest
/// off-diagonal entry if that is larger (Bunch–Kaufman's choice with no
/// threshold), among rows `k..nfs`; `None` if every entry is zero.
fn best_pivot(f: &[f64], m: usize, k: usize, nfs: usize, zero: f64) -> Option<(usize, usize)> {
    let mut diag = (0.0f64, NONE);
    let mut off = (0.0f64, NONE, NONE);
    for j in k..nfs {
        let d = f[j + j * m].abs();
        if d > diag.0 {
            diag = (d, j);
        }
        for i in j + 1..nfs {
            let v = f[i + j * m].abs();
            if v > off.0 {
                off = (v, i, j);
            }
        }
    }
    if diag.0 > zero && diag.0 >= 0.5 * off.0 {
        return Some((diag.1, NONE));
    }
    if off.0 > zero {
        let (_, i, j) = off;
        let det = f[i + i * m] * f[j + j * m] - off.0 * off.0;
        if det.abs() > zero * off.0 {
            return Some((j, i));
        }
    }
    None
}

/// Eliminates the 1×1 pivot `d` at `k`: `L(:, k) = f(:, k) / d`, the
/// rank-1 update of the fully summed columns `k + 1..nfs`, and the original
/// column's rows `nfs..m` appended to `w` (for [`update_contribution`]).
fn eliminate1(
    f: &mut [f64],
    m: usize,
    k: usize,
    nfs: usize,
    d: f64,
    work: &mut Vec<f64>,
    w: &mut Vec<f64>,
) {
    work.clear();
    work.extend_from_slice(&f[k + 1 + k * m..(k + 1) * m]);
    w.extend_from_slice(&f[nfs + k * m..(k + 1) * m]);
    let inv = 1.0 / d;
    for (t, j) in (k + 1..nfs).enumerate() {
        let wj = work[t];
        if wj == 0.0 {
            continue;
        }
        let lj = wj * inv;
        let col = &mut f[j + j * m..(j + 1) * m];
        for (x, &v) in col.iter_mut().zip(&work[t..]) {
            *x -= v * lj;
        }
    }
    for x in &mut f[k + 1 + k * m..(k + 1) * m] {
        *x *= inv;
    }
}

/// Eliminates the 2×2 pivot at `k, k + 1` with inverse `inv = [a, b, c]`,
/// updating the fully summed columns `k + 2..nfs`; the original columns'
/// rows `nfs..m` are appended to `w`.
#[allow(clippy::too_many_arguments)]
fn eliminate2(
    f: &mut [f64],
    m: usize,
    k: usize,
    nfs: usize,
    inv: [f64; 3],
    work: &mut Vec<f64>,
    w: &mut Vec<f64>,
) {
    let rest = m - k - 2;
    work.clear();
    work.extend_from_slice(&f[k + 2 + k * m..(k + 1) * m]);
    work.extend_from_slice(&f[k + 2 + (k + 1) * m..(k + 2) * m]);
    w.extend_from_slice(&f[nfs + k * m..(k + 1) * m]);
    w.extend_from_slice(&f[nfs + (k + 1) * m..(k + 2) * m]);
    let (w0, w1) = work.split_at(rest);
    for t in 0..nfs.saturating_sub(k + 2) {
        let j = k + 2 + t;
        let (a0, a1) = (w0[t], w1[t]);
        if a0 == 0.0 && a1 == 0.0 {
            continue;
        }
        // l_j = [a0, a1] P⁻¹.
        let l0 = a0 * inv[0] + a1 * inv[1];
        let l1 = a0 * inv[1] + a1 * inv[2];
        let col = &mut f[j + j * m..(j + 1) * m];
        for ((x, &v0), &v1) in col.iter_mut().zip(&w0[t..]).zip(&w1[t..]) {
            *x -= v0 * l0 + v1 * l1;
        }
    }
    for t in 0..rest {
        let (a0, a1) = (w0[t], w1[t]);
        f[k + 2 + t + k * m] = a0 * inv[0] + a1 * inv[1];
        f[k + 2 + t + (k + 1) * m] = a0 * inv[1] + a1 * inv[2];
    }
    f[k + 1 + k * m] = 0.0;
}

/// The Schur complement update of the rows and columns `nfs..m` by the
/// `ne` eliminated columns: `C −= L₂ W₂ᵀ`, where `L₂` holds rows `nfs..m`
/// of `L` and `W₂ = L₂ D` (the original columns, saved in `w`, `m − nfs`
/// values per pivot column). Four pivot columns at a time.
fn update_contribution(f: &mut [f64], m: usize, nfs: usize, ne: usize, w: &[f64]) {
    let r = m - nfs;
    if r == 0 || ne == 0 {
        return;
    }
    let (lpart, cpart) = f.split_at_mut(nfs * m);
    let lcol = |c: usize| &lpart[nfs + c * m..(c + 1) * m];
    let wcol = |c: usize| &w[c * r..(c + 1) * r];
    for j in 0..r {
        let col = &mut cpart[(j * m) + nfs + j..(j + 1) * m];
        let mut c = 0;
        while c + 4 <= ne {
            let (l0, l1, l2, l3) = (
                &lcol(c)[j..],
                &lcol(c + 1)[j..],
                &lcol(c + 2)[j..],
                &lcol(c + 3)[j..],
            );
            let (a0, a1, a2, a3) = (wcol(c)[j], wcol(c + 1)[j], wcol(c + 2)[j], wcol(c + 3)[j]);
            for ((((x, &p0), &p1), &p2), &p3) in col.iter_mut().zip(l0).zip(l1).zip(l2).zip(l3) {
                *x -= p0 * a0 + p1 * a1 + p2 * a2 + p3 * a3;
            }
            c += 4;
        }
        while c < ne {
            let a = wcol(c)[j];
            if a != 0.0 {
                for (x, &l) in col.iter_mut().zip(&lcol(c)[j..]) {
                    *x -= l * a;
                }
            }
            c += 1;
        }
    }
}
