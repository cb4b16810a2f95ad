//! The box cut into cells: the grid and its half stencil ([`grid`]), the reach of a
//! supercell shape ([`reach`]), strips of supercell rows for MPI ranks ([`decompose`]).

pub mod decompose;
pub mod grid;
pub mod reach;
