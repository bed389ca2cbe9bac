//! `rotorcast info`.

use super::GlobalOpts;
use crate::error::{Error, Result};
use clap::Args;

#[derive(Args, Debug)]
pub struct InfoArgs {}

pub fn run(_args: InfoArgs, _g: &GlobalOpts) -> Result<()> {
    Err(Error::Usage("`info` is not built yet".into()))
}
