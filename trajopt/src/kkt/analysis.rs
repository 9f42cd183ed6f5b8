//! Analysis: the fill-reducing ordering, the elimination tree in
//! postorder, and the supernodes (fronts) with their assembly maps.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::amd;
use faer::sparse::SymbolicSparseColMatRef;

use super::{FrontFactor, KktError, KktFactor, Node, Pattern, NONE};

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
            deadline: None,
            front_limit: None,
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
    pub(super) fn order_and_tree(&mut self) -> Result<(), KktError> {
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
