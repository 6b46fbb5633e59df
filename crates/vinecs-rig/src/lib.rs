//! Automatic rigging: bone-heat weights, parsing labels, vertex sets, geodesics.
