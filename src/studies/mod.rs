//! Studies over many designs: resolution sweeps and their charts' data, the stability
//! study, resolution specs.

pub(crate) mod spec;
pub(crate) mod stability;
pub(crate) mod sweep;

/// The header `head` and then `rows` as CSV text by the csv crate (RFC 4180: a field with
/// a comma, quote or line end is quoted; `\n` line ends). Writing into memory cannot fail;
/// if it did, the text would be cut short, never a panic.
pub(crate) fn csv_text(head: &[&str], rows: impl IntoIterator<Item = Vec<String>>) -> String {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    let mut ok = w.write_record(head).is_ok();
    for r in rows {
        if !ok {
            break;
        }
        ok = w.write_record(&r).is_ok();
    }
    let _ = w.flush();
    String::from_utf8_lossy(w.get_ref()).into_owned()
}
