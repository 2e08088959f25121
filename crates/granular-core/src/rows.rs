//! Tables of rows of fixed room: row r holds `len[r]` entries from `r·room`. Neighbour lists
//! keep their rows this way, and so do slotted cells ([`Grid::file_in_slots`]: those under
//! neighbour lists, and those of small crowded scenes), so that a row is one slice at a known
//! place, with no chain of loads to follow.
//!
//! [`Grid::file_in_slots`]: crate::cells::Grid::file_in_slots

/// The table `rows` (rows of `room` entries, row r holding `len[r]`) laid out again in rows of
/// `wider` entries, every other place holding `fill`, with `padding` more places at the end.
pub(crate) fn restride(
    rows: &[u32],
    len: &[u32],
    room: usize,
    wider: usize,
    fill: u32,
    padding: usize,
) -> Vec<u32> {
    let mut widened = vec![fill; len.len() * wider + padding];
    for (r, &n) in len.iter().enumerate() {
        let n = n as usize;
        widened[r * wider..r * wider + n].copy_from_slice(&rows[r * room..r * room + n]);
    }
    widened
}

/// Takes entry m off a row of `len` entries, the last entry taking its slot.
#[inline(always)]
pub(crate) fn remove_at(row: &mut [u32], len: &mut u32, m: usize) {
    row[m] = row[row.len() - 1];
    *len -= 1;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restriding_keeps_every_row_and_fills_the_rest() {
        let rows = [1, 2, 0, 3, 0, 0, 4, 5, 6];
        let widened = restride(&rows, &[2, 1, 3], 3, 5, u32::MAX, 2);
        let m = u32::MAX;
        assert_eq!(widened, [1, 2, m, m, m, 3, m, m, m, m, 4, 5, 6, m, m, m, m]);
        let mut row = [7, 8, 9];
        let mut len = 3;
        remove_at(&mut row, &mut len, 0);
        assert_eq!((&row[..len as usize], len), (&[9, 8][..], 2));
    }
}
