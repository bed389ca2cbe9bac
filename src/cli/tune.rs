//! `rotorcast tune`.

use super::GlobalOpts;
use crate::error::{Error, Result};
use clap::Args;

#[derive(Args, Debug)]
pub struct TuneArgs {}

pub fn run(_args: TuneArgs, _g: &GlobalOpts) -> Result<()> {
    Err(Error::Usage("`tune` is not built yet".into()))
}
