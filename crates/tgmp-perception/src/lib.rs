//! Point clouds to elevation maps, NaN filling and height-scan patches (being written).
