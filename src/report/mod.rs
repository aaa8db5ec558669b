//! Printable reports built from results: the driver's card ([`card`]) and the driver's actions
//! it lists ([`actions`]), a race's figures and the driver's target table ([`race`]), and how
//! times and gaps are printed ([`format`](mod@format)).
//!
//! A report is computed (simulations, re-optimisations) and rendered to text here; the command
//! line writes it.

pub mod actions;
pub mod card;
pub mod format;
pub mod race;
pub mod robust;
