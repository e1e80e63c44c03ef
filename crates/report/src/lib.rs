//! coadapt-report
