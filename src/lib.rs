//! fresco
