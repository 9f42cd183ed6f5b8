//! A multifrontal `LDLᵀ` with threshold pivoting for IPOPT's KKT systems.
//!
//! IPOPT solves augmented systems `K d = r`,
//! `K = [W + Σ + δ_w I, Jᵀ; J, −δ_c I]`, a few times per iteration, and
//! needs the inertia of `K` (its number of negative eigenvalues) to decide
//! on Hessian regularization. This module factors `P K Pᵀ = L D Lᵀ`, `L`
//! unit lower triangular and `D` block diagonal with 1×1 and 2×2 blocks, the
//! way HSL's MA27 and MA57 do (Duff and Reid's multifrontal method):
//!
//! 1. **Analysis** (once per sparsity structure). AMD (faer's) orders the
//!    pattern of `K`; the elimination tree is put in postorder, and columns
//!    with nested patterns are grouped into supernodes, each one dense
//!    *front*.
//! 2. **Factorization.** The fronts are processed children first. A front
//!    holds its supernode's entries of `K` and its children's Schur
//!    complements (*contribution blocks*, kept on a stack). Its pivots are
//!    chosen by the threshold test of Duff and Reid: a 1×1 pivot `a_jj`
//!    must satisfy `|a_jj| ≥ u · max_i |a_ij|`, a 2×2 pivot `P` must satisfy
//!    `|P⁻¹| [max_i |a_ij|, max_i |a_ir|]ᵀ ≤ [1/u, 1/u]ᵀ`, with `u` IPOPT's
//!    `ma27_pivtol`. A column that finds no acceptable pivot in its front is
//!    *delayed*: it goes to the parent's front, where more rows are fully
//!    summed. This is what makes the factorization stable on KKT matrices
//!    whose constraint rows have zero diagonals.
//! 3. **Solve.** Forward substitution with `L`, the block diagonal `D`, and
//!    back substitution with `Lᵀ`.
//!
//! By Sylvester's law the inertia of `K` is that of `D`: a 1×1 block counts
//! by its sign, a 2×2 block by its determinant's (negative: one negative
//! eigenvalue) and trace's (both eigenvalues have its sign).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::amd;
use faer::sparse::SymbolicSparseColMatRef;

use crate::linsolve::Inertia;

const NONE: usize = usize::MAX;

/// Below this fraction of the largest entry of `K`, a pivot is zero.
pub const ZERO_PIVOT: f64 = 1e-20;

/// Why a KKT matrix could not be analysed or factored.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KktError {
    /// A triplet index is outside `0..n`.
    #[error("entry {entry} at ({row}, {col}) is outside a {n}×{n} matrix")]
    IndexOutOfRange {
        /// Triplet position.
        entry: usize,
        /// Its row (0-based).
        row: usize,
        /// Its column (0-based).
        col: usize,
        /// The dimension.
        n: usize,
    },
    /// The ordering failed (faer's error text).
    #[error("ordering failed: {0}")]
    Analysis(String),
    /// The value array is shorter than the structure.
    #[error("{got} values for {expected} structural entries")]
    ValueCount {
        /// Values given.
        got: usize,
        /// Entries in the structure.
        expected: usize,
    },
    /// A non-finite value.
    #[error("non-finite value in the matrix")]
    NotFinite,
    /// A solve was asked of no factor (none yet, or the latest
    /// factorization failed), or with a right-hand side of the wrong length.
    #[error("no factor to solve with (or a right-hand side of {got} values for {n})")]
    NotFactored {
        /// Length of the right-hand side.
        got: usize,
        /// The dimension.
        n: usize,
    },
    /// The matrix is singular to working precision (`rank` of `n`).
    #[error("singular matrix (numerical rank {rank} of {n})")]
    Singular {
        /// Pivots found.
        rank: usize,
        /// The dimension.
        n: usize,
    },
}

/// One supernode of the assembly tree (columns in the postordered numbering).
///
/// A front's local layout, before delayed rows are added in front, is the
/// supernode's columns `first..end` and then `rows`.
#[derive(Debug, Clone)]
struct Node {
    /// Its columns `first..end`.
    first: usize,
    end: usize,
    /// Number of children (their contribution blocks are on top of the stack).
    children: usize,
    /// Rows below the supernode, ascending.
    rows: Vec<usize>,
    /// Local position of each of `rows` in the parent's layout.
    up: Vec<usize>,
    /// Entries of `K` assembled here: `(value slot, local row, local col)`,
    /// local row ≥ local col.
    entries: Vec<(usize, usize, usize)>,
}

/// Column patterns, flat: column `j` is `row[ptr[j]..ptr[j + 1]]`.
struct Pattern {
    ptr: Vec<usize>,
    row: Vec<usize>,
}

impl Pattern {
    fn col(&self, j: usize) -> &[usize] {
        &self.row[self.ptr[j]..self.ptr[j + 1]]
    }
}

/// Supernodes of the postordered elimination tree `parent` (with child
/// counts `nchild` and column patterns `lpat` of `L`): fundamental supernodes,
/// then CHOLMOD's relaxed amalgamation (a child whose columns precede its
/// parent's merges into it when the merged front has at most 4 columns, or
/// at most 16 with under 80% explicit zeros, or at most 48 with under 10%;
/// single-column children flagged in `force` always merge).
/// `keys` are the `(col, row)` value slots in the input numbering, `inv`
/// maps it to the postordered one.
fn supernodes(
    parent: &[usize],
    nchild: &[usize],
    lpat: &Pattern,
    keys: &[(usize, usize)],
    inv: &[usize],
    force: &[bool],
) -> Result<Vec<Node>, KktError> {
    let n = parent.len();
    let mut starts = Vec::new();
    for j in 0..n {
        let joins = j > 0
            && parent[j - 1] == j
            && nchild[j] == 1
            && lpat.col(j - 1).len() == lpat.col(j).len() + 1;
        if !joins {
            starts.push(j);
        }
    }
    starts.push(n);
    let ns = starts.len() - 1;
    let mut sn_of = vec![0usize; n];
    for s in 0..ns {
        sn_of[starts[s]..starts[s + 1]].fill(s);
    }
    let end: Vec<usize> = starts[1..].to_vec();
    let mut first: Vec<usize> = starts[..ns].to_vec();
    let sparent: Vec<usize> = (0..ns)
        .map(|s| match parent[end[s] - 1] {
            NONE => NONE,
            p => sn_of[p],
        })
        .collect();
    let mut nnz: Vec<usize> = (0..ns)
        .map(|s| (first[s]..end[s]).map(|j| lpat.col(j).len() + 1).sum())
        .collect();
    let rows_len: Vec<usize> = (0..ns).map(|s| lpat.col(end[s] - 1).len()).collect();
    let mut rep: Vec<usize> = (0..ns).collect();
    let find = |rep: &[usize], mut x: usize| {
        while rep[x] != x {
            x = rep[x];
        }
        x
    };
    for s in (0..ns).rev() {
        if sparent[s] == NONE {
            continue;
        }
        let p = find(&rep, sparent[s]);
        if end[s] != first[p] {
            continue;
        }
        let nc = (end[s] - first[s]) + (end[p] - first[p]);
        let stored = nc * (nc + 1) / 2 + nc * rows_len[p];
        let zeros = stored.saturating_sub(nnz[s] + nnz[p]) as f64 / stored as f64;
        let forced = end[s] - first[s] == 1 && force[first[s]];
        if forced || nc <= 4 || (nc <= 16 && zeros < 0.8) || (nc <= 48 && zeros < 0.1) {
            first[p] = first[s];
            nnz[p] += nnz[s];
            rep[s] = p;
        }
    }
    // The merged supernodes in column order (a postorder).
    let mut reps: Vec<usize> = (0..ns).filter(|&s| rep[s] == s).collect();
    reps.sort_unstable_by_key(|&s| first[s]);
    let mut node_of = vec![0usize; n];
    for (t, &s) in reps.iter().enumerate() {
        node_of[first[s]..end[s]].fill(t);
    }
    let mut nodes: Vec<Node> = reps
        .iter()
        .map(|&s| Node {
            first: first[s],
            end: end[s],
            children: 0,
            rows: lpat.col(end[s] - 1).to_vec(),
            up: Vec::new(),
            entries: Vec::new(),
        })
        .collect();
    let local = |node: &Node, g: usize| -> Option<usize> {
        if (node.first..node.end).contains(&g) {
            Some(g - node.first)
        } else {
            node.rows
                .binary_search(&g)
                .ok()
                .map(|i| node.end - node.first + i)
        }
    };
    for t in 0..nodes.len() {
        let Some(&p) = nodes[t].rows.first() else {
            continue;
        };
        let pt = node_of[p];
        nodes[pt].children += 1;
        let up: Option<Vec<usize>> = nodes[t]
            .rows
            .iter()
            .map(|&g| local(&nodes[pt], g))
            .collect();
        nodes[t].up = up.ok_or_else(|| {
            KktError::Analysis(format!(
                "supernode {t}'s rows are not in its parent's front"
            ))
        })?;
    }
    // Each value slot is assembled at the node of its earlier column.
    for (k, &(c, r)) in keys.iter().enumerate() {
        let (a, b) = (inv[r], inv[c]);
        let (row, col) = (a.max(b), a.min(b));
        let t = node_of[col];
        let lr = local(&nodes[t], row)
            .ok_or_else(|| KktError::Analysis(format!("entry ({row}, {col}) outside its front")))?;
        let lc = col - nodes[t].first;
        nodes[t].entries.push((k, lr, lc));
    }
    Ok(nodes)
}

/// The numeric factor of one front.
#[derive(Debug, Clone, Default)]
struct FrontFactor {
    /// Global (postordered) indices of the front's rows, pivots first.
    index: Vec<usize>,
    /// Pivots eliminated.
    eliminated: usize,
    /// `L` below the pivots: column `c` holds rows `c+1..m` at `c * m`.
    l: Vec<f64>,
    /// Pivot blocks: `(position, size)` and the inverse `[a, b, c]` of
    /// `[[d00, d10], [d10, d11]]` (size 2) or `[1/d, 0, 0]` (size 1).
    pivots: Vec<(usize, usize, [f64; 3])>,
}

/// The analysed structure and the latest numeric factor of one KKT matrix.
pub struct KktFactor {
    n: usize,
    /// Input triplet `k` adds its value to `values[slot[k]]`.
    slot: Vec<usize>,
    values: Vec<f64>,
    /// The value slots `(col, row)`, `row ≥ col`, sorted.
    keys: Vec<(usize, usize)>,
    /// The full symmetric pattern, by column.
    fptr: Vec<usize>,
    frow: Vec<usize>,
    /// `order[new] = old`.
    order: Vec<usize>,
    nodes: Vec<Node>,
    factors: Vec<FrontFactor>,
    // Workspace.
    front: Vec<f64>,
    stack_val: Vec<f64>,
    stack_idx: Vec<usize>,
    /// `(value offset, index offset, size, delayed, node)` of each stacked block.
    stack: Vec<(usize, usize, usize, usize, usize)>,
    map: Vec<usize>,
    wcb: Vec<f64>,
    work: Vec<f64>,
    x: Vec<f64>,
    factored: bool,
    /// Pivots delayed in the latest factorization (summed over fronts).
    delayed: usize,
    /// Inertia of the latest factor (through [`crate::linsolve::LdlSolver`]).
    inertia: Option<Inertia>,
}

impl std::fmt::Debug for KktFactor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KktFactor")
            .field("n", &self.n)
            .field("entries", &self.slot.len())
            .field("supernodes", &self.nodes.len())
            .field("factored", &self.factored)
            .finish()
    }
}

impl KktFactor {
    /// Analyses the structure of an `n × n` symmetric matrix given by
    /// 0-based triplets of either triangle (duplicates are summed).
    ///
    /// # Errors
    /// [`KktError::IndexOutOfRange`] for an index outside `0..n`,
    /// [`KktError::Analysis`] if the ordering fails.
    pub fn analyze(n: usize, rows: &[usize], cols: &[usize]) -> Result<Self, KktError> {
        // Lower-triangle coordinates (row ≥ col).
        let mut coords: Vec<(usize, usize)> = Vec::with_capacity(rows.len());
        for (entry, (&r, &c)) in rows.iter().zip(cols).enumerate() {
            if r >= n || c >= n {
                return Err(KktError::IndexOutOfRange {
                    entry,
                    row: r,
                    col: c,
                    n,
                });
            }
            coords.push((r.max(c), r.min(c)));
        }
        // Unique lower entries (plus the diagonal): the value slots, by
        // column (a bucket pass, then a sort within each short column).
        let mut ptr = vec![1usize; n + 1];
        ptr[n] = 0;
        for &(_, c) in &coords {
            ptr[c] += 1;
        }
        let mut start = 0;
        for p in ptr.iter_mut() {
            let count = *p;
            *p = start;
            start += count;
        }
        let mut fill = ptr.clone();
        let mut bucket = vec![(0usize, NONE); start];
        for c in 0..n {
            bucket[fill[c]] = (c, NONE);
            fill[c] += 1;
        }
        for (entry, &(r, c)) in coords.iter().enumerate() {
            bucket[fill[c]] = (r, entry);
            fill[c] += 1;
        }
        let mut keys: Vec<(usize, usize)> = Vec::with_capacity(start);
        let mut slot = vec![0usize; coords.len()];
        for c in 0..n {
            let column = &mut bucket[ptr[c]..ptr[c + 1]];
            column.sort_unstable();
            for &(r, entry) in column.iter() {
                if keys.last() != Some(&(c, r)) {
                    keys.push((c, r));
                }
                if entry != NONE {
                    slot[entry] = keys.len() - 1;
                }
            }
        }
        // The full symmetric pattern: in key order, column x receives its
        // upper entries (ascending) before its diagonal and lower ones, so
        // each column comes out sorted.
        let mut fptr = vec![0usize; n + 1];
        for &(c, r) in &keys {
            fptr[c + 1] += 1;
            if r != c {
                fptr[r + 1] += 1;
            }
        }
        for c in 0..n {
            fptr[c + 1] += fptr[c];
        }
        let mut next = fptr.clone();
        let mut frow = vec![0usize; fptr[n]];
        for &(c, r) in &keys {
            frow[next[c]] = r;
            next[c] += 1;
            if r != c {
                frow[next[r]] = c;
                next[r] += 1;
            }
        }
        Ok(Self {
            n,
            slot,
            values: vec![0.0; keys.len()],
            keys,
            fptr,
            frow,
            order: (0..n).collect(),
            nodes: Vec::new(),
            factors: Vec::new(),
            front: Vec::new(),
            map: Vec::new(),
            wcb: Vec::new(),
            stack_val: Vec::new(),
            stack_idx: Vec::new(),
            stack: Vec::new(),
            work: Vec::new(),
            x: vec![0.0; n],
            factored: false,
            delayed: 0,
            inertia: None,
        })
    }

    /// The ordering and the assembly tree, built at the first
    /// factorization because they use its values. AMD orders the pattern;
    /// the elimination tree is postordered with each leaf whose diagonal is
    /// zero (a constraint row AMD eliminates first) visited last among its
    /// siblings, so it sits just before its parent and [`supernodes`]
    /// merges it into the parent's front. A zero 1×1 pivot alone in a leaf
    /// could only be delayed: on paper-two-by-two such leaves made 875 of
    /// the first factorization's 1,038 delayed pivots. (Pairing each
    /// constraint row with a variable before AMD, as matching orderings
    /// do, also avoids the delays, but gave AMD 20–30% more fill here.)
    fn order_and_tree(&mut self) -> Result<(), KktError> {
        let n = self.n;
        let (keys, fptr, frow) = (&self.keys, &self.fptr, &self.frow);
        let value = |i: usize, j: usize| {
            let key = (i.min(j), i.max(j));
            keys.binary_search(&key).map_or(0.0, |k| self.values[k])
        };
        let pattern = SymbolicSparseColMatRef::new_checked(n, n, fptr, None, frow);
        let mut amd_order = vec![0usize; n];
        let mut amd_inv = vec![0usize; n];
        amd::order(
            &mut amd_order,
            &mut amd_inv,
            pattern,
            amd::Control::default(),
            MemStack::new(&mut MemBuffer::new(amd::order_scratch::<usize>(
                n,
                frow.len(),
            ))),
        )
        .map_err(|e| KktError::Analysis(format!("{e:?}")))?;
        // Elimination tree in the AMD numbering (Liu's algorithm).
        let parent_amd = etree(n, fptr, frow, &amd_order, &amd_inv);
        // Postorder it: order[new] = old.
        let mut has_child = vec![false; n];
        for &p in &parent_amd {
            if p != NONE {
                has_child[p] = true;
            }
        }
        let zleaf_amd: Vec<bool> = (0..n)
            .map(|a| !has_child[a] && value(amd_order[a], amd_order[a]) == 0.0)
            .collect();
        let post = postorder(&parent_amd, &zleaf_amd);
        let order: Vec<usize> = post.iter().map(|&a| amd_order[a]).collect();
        let mut inv = vec![0usize; n];
        for (new, &old) in order.iter().enumerate() {
            inv[old] = new;
        }
        // Column patterns of L in the new numbering (row-merge), stored flat.
        let mut parent = vec![NONE; n];
        let mut nchild = vec![0usize; n];
        let (mut head, mut next) = (vec![NONE; n], vec![NONE; n]);
        let mut lptr = Vec::with_capacity(n + 1);
        lptr.push(0);
        let mut lrow: Vec<usize> = Vec::with_capacity(4 * frow.len());
        let mut mark = vec![NONE; n];
        for j in 0..n {
            let old = order[j];
            let begin = lrow.len();
            mark[j] = j;
            for &r in &frow[fptr[old]..fptr[old + 1]] {
                let i = inv[r];
                if i > j && mark[i] != j {
                    mark[i] = j;
                    lrow.push(i);
                }
            }
            let mut c = head[j];
            while c != NONE {
                for t in lptr[c]..lptr[c + 1] {
                    let i = lrow[t];
                    if i > j && mark[i] != j {
                        mark[i] = j;
                        lrow.push(i);
                    }
                }
                c = next[c];
            }
            lrow[begin..].sort_unstable();
            if let Some(&p) = lrow.get(begin) {
                parent[j] = p;
                nchild[p] += 1;
                next[j] = head[p];
                head[p] = j;
            }
            lptr.push(lrow.len());
        }
        let lpat = Pattern {
            ptr: lptr,
            row: lrow,
        };
        let force: Vec<bool> = post.iter().map(|&a| zleaf_amd[a]).collect();
        self.nodes = supernodes(&parent, &nchild, &lpat, keys, &inv, &force)?;
        self.factors = vec![FrontFactor::default(); self.nodes.len()];
        self.order = order;
        Ok(())
    }

    /// The number of supernodes (fronts).
    pub fn supernodes(&self) -> usize {
        self.nodes.len()
    }

    /// Pivots delayed to a parent front in the latest factorization.
    pub fn delayed(&self) -> usize {
        self.delayed
    }

    /// Factors the matrix with the given triplet values (in the order of the
    /// analysis) and threshold `u` (clamped to `[0, 0.5]`). Returns the
    /// number of negative eigenvalues.
    ///
    /// # Errors
    /// [`KktError::ValueCount`] for too few values, [`KktError::NotFinite`]
    /// for a NaN or infinite value, [`KktError::Singular`] when a pivot is
    /// zero to working precision.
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
        let mut negative = 0;
        let mut rank = 0;
        for s in 0..self.nodes.len() {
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
        if !self.factored || rhs.len() != self.n {
            return false;
        }
        let x = &mut self.x;
        for (new, &old) in self.order.iter().enumerate() {
            x[new] = rhs[old];
        }
        // Each front works on a gathered copy of its rows.
        let local = &mut self.work;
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

/// Elimination tree of the symmetric pattern `(ptr, row)` permuted by
/// `order` (`order[new] = old`, `inv[old] = new`), as `parent[new]`.
fn etree(n: usize, ptr: &[usize], row: &[usize], order: &[usize], inv: &[usize]) -> Vec<usize> {
    let mut parent = vec![NONE; n];
    let mut ancestor = vec![NONE; n];
    for (j, &old) in order.iter().enumerate() {
        for &r in &row[ptr[old]..ptr[old + 1]] {
            let mut i = inv[r];
            while i != NONE && i < j {
                let next = ancestor[i];
                ancestor[i] = j;
                if next == NONE {
                    parent[i] = j;
                }
                i = next;
            }
        }
    }
    parent
}

/// A postorder of the forest `parent`: `post[k]` is the k-th node visited.
fn postorder(parent: &[usize], last: &[bool]) -> Vec<usize> {
    let n = parent.len();
    let mut head = vec![NONE; n];
    let mut next = vec![NONE; n];
    // Children lists in ascending order, those flagged `last` after the rest.
    for pass in [true, false] {
        for j in (0..n).rev() {
            if parent[j] != NONE && last[j] == pass {
                next[j] = head[parent[j]];
                head[parent[j]] = j;
            }
        }
    }
    let mut post = Vec::with_capacity(n);
    let mut stack = Vec::new();
    for root in (0..n).filter(|&j| parent[j] == NONE) {
        stack.push(root);
        while let Some(&top) = stack.last() {
            let child = head[top];
            if child == NONE {
                stack.pop();
                post.push(top);
            } else {
                head[top] = next[child];
                stack.push(child);
            }
        }
    }
    post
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

impl crate::linsolve::LdlSolver for KktFactor {
    fn analyse(n: usize, rows: &[usize], cols: &[usize]) -> Result<Self, KktError> {
        Self::analyze(n, rows, cols)
    }

    fn factor(&mut self, values: &[f64], pivot_tolerance: f64) -> Result<Inertia, KktError> {
        let negative = self.factorize(values, pivot_tolerance)?;
        let inertia = Inertia {
            positive: self.n - negative,
            negative,
            zero: 0,
        };
        self.inertia = Some(inertia);
        Ok(inertia)
    }

    fn solve(&mut self, rhs: &mut [f64]) -> Result<(), KktError> {
        if KktFactor::solve(self, rhs) {
            Ok(())
        } else {
            Err(KktError::NotFactored {
                got: rhs.len(),
                n: self.n,
            })
        }
    }

    fn inertia(&self) -> Option<Inertia> {
        if self.factored {
            self.inertia
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dense symmetric matrix as lower triplets.
    fn triplets(a: &[Vec<f64>]) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
        let (mut r, mut c, mut v) = (Vec::new(), Vec::new(), Vec::new());
        for (i, row) in a.iter().enumerate() {
            for (j, &x) in row.iter().enumerate().take(i + 1) {
                if x != 0.0 || i == j {
                    r.push(i);
                    c.push(j);
                    v.push(x);
                }
            }
        }
        (r, c, v)
    }

    fn mul(a: &[Vec<f64>], x: &[f64]) -> Vec<f64> {
        a.iter()
            .map(|row| row.iter().zip(x).map(|(p, q)| p * q).sum())
            .collect()
    }

    /// A KKT matrix `[H Jᵀ; Jᵀ 0]` with a zero-diagonal constraint block
    /// solves exactly and reports `m` negative eigenvalues.
    #[test]
    fn kkt_with_zero_diagonal() {
        // H = diag(2, 1, 3, 1), J = [[1, 1, 0, 0], [0, 1, 0, 1]].
        let a = vec![
            vec![2.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            vec![0.0, 1.0, 0.0, 0.0, 1.0, 1.0],
            vec![0.0, 0.0, 3.0, 0.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.0, 1.0, 0.0, 1.0],
            vec![1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            vec![0.0, 1.0, 0.0, 1.0, 0.0, 0.0],
        ];
        let (r, c, v) = triplets(&a);
        let mut f = KktFactor::analyze(6, &r, &c).expect("analysis");
        assert_eq!(f.factorize(&v, 1e-8).expect("factorization"), 2);
        let x = [1.0, -2.0, 0.5, 3.0, -1.0, 2.0];
        let mut b = mul(&a, &x);
        assert!(f.solve(&mut b));
        for (p, q) in b.iter().zip(&x) {
            assert!((p - q).abs() < 1e-12, "{p} vs {q}");
        }
    }
}
