//! The command line (clap).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// simctl — the SIM command-line client.
///
/// Token: --token, else SIM_TOKEN, else `token = ...` in the config file
/// (--config, SIM_CONFIG, ~/.config/simctl/config). Exit codes: 0 ok,
/// 1 other error, 2 usage, 3 not found, 4 unauthenticated/denied,
/// 5 refused (invalid argument, failed precondition, ...), 6 unavailable.
#[derive(Debug, Parser)]
#[command(name = "simctl", version, about, long_about)]
pub struct Cli {
    /// Gateway URL (default http://127.0.0.1:50051; env SIM_ENDPOINT).
    #[arg(long, global = true)]
    pub endpoint: Option<String>,
    /// Bearer token (env SIM_TOKEN).
    #[arg(long, global = true, hide_env_values = true)]
    pub token: Option<String>,
    /// Config file with `endpoint = ...` and `token = ...` lines.
    #[arg(long, global = true)]
    pub config: Option<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long, global = true)]
    pub json: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Who the token belongs to.
    Whoami,
    /// Sites.
    #[command(subcommand)]
    Sites(SitesCmd),
    /// Structures of a site.
    #[command(subcommand)]
    Structures(StructuresCmd),
    /// Maps of a site and their assets.
    #[command(subcommand)]
    Maps(MapsCmd),
    /// Inspections of a site.
    #[command(subcommand)]
    Inspections(InspectionsCmd),
    /// Defect annotations.
    #[command(subcommand)]
    Annotations(AnnotationsCmd),
    /// The change between two inspections of a structure.
    Compare(CompareArgs),
    /// An element's condition over every inspection.
    History {
        /// `sites/{site}/structures/{structure}/elements/{element}`.
        element: String,
    },
    /// Export an inspection to a file.
    Export(ExportArgs),
    /// Access tokens (admins).
    #[command(subcommand)]
    Tokens(TokensCmd),
}

#[derive(Debug, Subcommand)]
pub enum SitesCmd {
    List,
    Get {
        name: String,
    },
    Create {
        id: String,
        #[arg(long, default_value = "")]
        display_name: String,
        /// `LAT,LNG` in WGS 84.
        #[arg(long)]
        location: Option<String>,
    },
}

#[derive(Debug, Subcommand)]
pub enum StructuresCmd {
    /// Structures of `sites/{site}`.
    List { site: String },
    Create {
        site: String,
        id: String,
        #[arg(long, default_value = "")]
        display_name: String,
        #[arg(long = "type", default_value = "")]
        structure_type: String,
    },
    /// Elements of `sites/{site}/structures/{structure}`.
    Elements { structure: String },
    /// Adds an element to a structure.
    AddElement {
        structure: String,
        id: String,
        #[arg(long = "type", default_value = "")]
        element_type: String,
    },
}

#[derive(Debug, Subcommand)]
pub enum MapsCmd {
    List {
        site: String,
    },
    Get {
        name: String,
    },
    Create {
        site: String,
        id: String,
        #[arg(long, default_value = "m_r")]
        frame: String,
        #[arg(long, value_enum, default_value = "point-cloud")]
        kind: MapKindArg,
        #[arg(long, default_value = "")]
        display_name: String,
    },
    /// Uploads a file as an asset of `sites/{site}/maps/{map}`, with a progress
    /// bar. Resumable: re-running the same upload after a failure continues
    /// where it stands — an asset already stored with the same SHA-256 is not
    /// sent again, and a retried upload reuses its request id, so it never
    /// creates a duplicate.
    Upload {
        map: String,
        file: PathBuf,
        /// Asset id (default: the file's stem, lower-cased).
        #[arg(long)]
        asset_id: Option<String>,
        /// Media type (default from the extension).
        #[arg(long)]
        media_type: Option<String>,
        /// Hide the progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Downloads an asset `sites/{site}/maps/{map}/assets/{asset}`.
    Download {
        asset: String,
        #[arg(short, long)]
        output: PathBuf,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum MapKindArg {
    PointCloud,
    Mesh,
}

#[derive(Debug, Subcommand)]
pub enum InspectionsCmd {
    List {
        site: String,
        /// Only inspections of this structure.
        #[arg(long)]
        structure: Option<String>,
    },
    Get {
        name: String,
    },
    Create {
        site: String,
        id: String,
        #[arg(long)]
        structure: String,
        #[arg(long)]
        map: Option<String>,
        #[arg(long, default_value = "")]
        display_name: String,
        /// Start time (RFC 3339).
        #[arg(long)]
        start: Option<String>,
    },
}

#[derive(Debug, Subcommand)]
pub enum AnnotationsCmd {
    /// Lists annotations of `sites/{site}/inspections/{inspection}`, or of every
    /// inspection with `sites/{site}/inspections/-`, with every filter.
    List(ListAnnotationsArgs),
    Get {
        name: String,
    },
    /// Records a defect in `sites/{site}/inspections/{inspection}`.
    Create(CreateAnnotationArgs),
}

#[derive(Debug, Args)]
pub struct CreateAnnotationArgs {
    pub inspection: String,
    /// Optional id (generated when absent).
    #[arg(long)]
    pub id: Option<String>,
    /// Defect type (crack, spalling, ...).
    #[arg(long = "type")]
    pub defect_type: String,
    #[arg(long)]
    pub element: Option<String>,
    /// A point `X,Y,Z` in the map frame.
    #[arg(long, allow_hyphen_values = true, conflicts_with = "boundary")]
    pub point: Option<String>,
    /// A polygon `X,Y,Z;X,Y,Z;...` (at least 3 points) in the map frame.
    #[arg(long, allow_hyphen_values = true)]
    pub boundary: Option<String>,
    /// Frame of `--boundary` (must be the map's).
    #[arg(long, default_value = "m_r")]
    pub frame: String,
    #[arg(long, default_value_t = 0.0)]
    pub area: f64,
    #[arg(long, default_value_t = 0.0)]
    pub length: f64,
    #[arg(long, default_value_t = 0.0)]
    pub width_mm: f64,
    /// Condition state 1-4 (0 = not rated).
    #[arg(long, default_value_t = 0)]
    pub cs: i32,
    #[arg(long, default_value = "")]
    pub notes: String,
}

#[derive(Debug, Args)]
pub struct ListAnnotationsArgs {
    pub parent: String,
    #[arg(long)]
    pub structure: Option<String>,
    #[arg(long)]
    pub element: Option<String>,
    /// Defect types (repeat or comma-separate): crack, spalling, corrosion,
    /// efflorescence, delamination, exposed-rebar, scaling, other.
    #[arg(long = "type", value_delimiter = ',')]
    pub types: Vec<String>,
    /// Created at or after (RFC 3339).
    #[arg(long)]
    pub created_after: Option<String>,
    /// Created before (RFC 3339).
    #[arg(long)]
    pub created_before: Option<String>,
    /// Within `--radius` metres of `X,Y,Z` (map frame).
    #[arg(long, requires = "radius", allow_hyphen_values = true)]
    pub near: Option<String>,
    #[arg(long, requires = "near")]
    pub radius: Option<f64>,
    /// Intersecting the box `MINX,MINY,MINZ,MAXX,MAXY,MAXZ` (map frame).
    #[arg(long = "box", allow_hyphen_values = true)]
    pub within_box: Option<String>,
    /// Frame of `--box` (must be the map's).
    #[arg(long, default_value = "")]
    pub frame: String,
    /// Stop after this many annotations (all pages are read otherwise).
    #[arg(long)]
    pub limit: Option<usize>,
}

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// The later inspection `sites/{site}/inspections/{inspection}`.
    pub inspection: String,
    /// The earlier inspection (default: the previous one of the structure).
    #[arg(long)]
    pub baseline: Option<String>,
    #[arg(long)]
    pub max_distance: Option<f64>,
    #[arg(long)]
    pub min_overlap: Option<f64>,
    #[arg(long)]
    pub size_tolerance: Option<f64>,
    /// Also list unchanged defects.
    #[arg(long)]
    pub all: bool,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FormatArg {
    Geojson,
    Csv,
    ConditionCsv,
    Bcf,
    Html,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    pub inspection: String,
    #[arg(long, short, value_enum)]
    pub format: FormatArg,
    /// Output file (default: the name the server gives, in the current directory).
    #[arg(long, short)]
    pub output: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum TokensCmd {
    List,
    /// Mints a token; prints its secret once.
    Create {
        #[arg(long, value_enum)]
        role: RoleArg,
        /// Site ids (comma-separated), `*` for all.
        #[arg(long, value_delimiter = ',', required = true)]
        sites: Vec<String>,
        #[arg(long, default_value = "")]
        display_name: String,
    },
    Delete {
        name: String,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum RoleArg {
    Inspector,
    RemoteExpert,
    Robot,
    AssetManager,
    Admin,
}
