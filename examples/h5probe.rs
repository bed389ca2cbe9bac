use hdf5_pure::File;
fn main() {
    for p in std::env::args().skip(1) {
        let f = File::open_streaming(&p).unwrap();
        println!("== {p} root attrs {:?}", f.root().attrs());
        println!("groups {:?}", f.root().groups());
        for ds in ["/CD/events", "/CD/indexes", "/EXT_TRIGGER/events"] {
            match f.dataset(ds) {
                Ok(d) => {
                    println!("{ds}: shape {:?} chunk {:?} filters {:?} layout {:?} attrs {:?} esize {:?}", d.shape(), d.chunk_shape(), d.filter_pipeline(), d.layout(), d.attrs(), d.element_size());
                    println!("  datatype {:?}", d.datatype());
                    match d.chunks() { Ok(c) => { println!("  nchunks {} first {:?} last {:?}", c.len(), c.first(), c.last()); } Err(e) => println!("  chunks err {e}") }
                    if ds != "/CD/events" { match d.read_raw() { Ok(r) => println!("  raw {} bytes {:?}", r.len(), &r[..r.len().min(64)]), Err(e) => println!("  raw err {e}") } }
                }
                Err(e) => println!("{ds}: {e}"),
            }
        }
    }
}
