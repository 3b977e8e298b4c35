//! Reports: tables and JSON lines.
