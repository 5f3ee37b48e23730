//! Tandem's validation campaigns (docs/validation.md, "Validation campaign"): thousands of
//! randomized episodes the controller has never seen, each a complete scenario file drawn from
//! a versioned [`profile`] as a function of `(seed, index)` ([`generate`]), run J at a time
//! through exactly the simulator's code path of `tandem run` (`tandem_sim::run`), with every
//! contact and near contact attributed to the robot or to the person from the exact ground
//! truth ([`attribution`]), the episode's figures ([`metrics`]), the campaign's totals and
//! worst cases ([`campaign`]) and its files ([`table`], [`report`]). A campaign splits into
//! disjoint shards that [`campaign::merge`] joins into the outputs of one run.
//!
//! The controller is run as shipped: nothing in it knows it is in a campaign.

pub mod attribution;
pub mod campaign;
pub mod generate;
pub mod metrics;
pub mod profile;
pub mod report;
pub mod table;

pub use campaign::{Campaign, Plan, Shard};
pub use profile::Profile;

/// Why a campaign cannot run or be written.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// A profile that does not parse or breaks a rule.
    #[error("{origin}: {message}")]
    Profile {
        /// File or shipped name.
        origin: String,
        /// What is wrong (with the line for a parse error).
        message: String,
    },
    /// The profile does not produce valid episodes.
    #[error("generating episodes: {0}")]
    Generate(String),
    /// A bad `--shard`.
    #[error("shard `{0}`: expected K/M with 1 ≤ K ≤ M")]
    Shard(String),
    /// Shard outputs that do not make one campaign.
    #[error("merge: {0}")]
    Merge(String),
    /// A file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The system's message.
        message: String,
    },
    /// A table that cannot be written or does not parse.
    #[error("{path}: {source}")]
    Table {
        /// The file.
        path: String,
        /// What is wrong.
        source: table::TableError,
    },
    /// A campaign's JSON file that does not parse.
    #[error("{path}: {source}")]
    Json {
        /// The file.
        path: String,
        /// What is wrong.
        source: serde_json::Error,
    },
}

impl CampaignError {
    pub(crate) fn io(path: &std::path::Path, e: impl std::fmt::Display) -> CampaignError {
        CampaignError::Io { path: path.display().to_string(), message: e.to_string() }
    }
}
