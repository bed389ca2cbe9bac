//! `rotorcast rpm`.

use super::GlobalOpts;
use crate::error::{Error, Result};
use clap::Args;

#[derive(Args, Debug)]
pub struct RpmArgs {}

pub fn run(_args: RpmArgs, _g: &GlobalOpts) -> Result<()> {
    Err(Error::Usage("`rpm` is not built yet".into()))
}
