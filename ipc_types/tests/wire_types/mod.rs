//! Every wire type of `covrank_ipc.h` with its C name and fields, in declaration order: the one
//! list the layout tests walk (this crate's C compiler check, and capi's `wire_layout.h`).

/// Invokes `$m!(RustType, "c_name_t", [field, ...]);` for every wire type.
macro_rules! for_each_wire_type {
    ($m:ident) => {
        $m!(
            ObservationEvent,
            "covrank_observation_event_t",
            [sequence, host, x, y, azimuth_deg, cost, id, kind, instrument]
        );
        $m!(
            GridHeader,
            "covrank_grid_header_t",
            [sequence, host, version, cell_size, row0, col0, rows, cols, kind, scope, _pad]
        );
        $m!(Request, "covrank_request_t", [sequence, host, kind, _pad]);
        $m!(
            Answer,
            "covrank_answer_t",
            [sequence, host, epoch, expected_sequence, holder, code, field, flags, _pad, field_name]
        );
        $m!(RankEntry, "covrank_rank_entry_t", [contribution, cost, id, state, _pad]);
        $m!(
            RankingHeader,
            "covrank_ranking_header_t",
            [
                epoch,
                host,
                last_sequence,
                ranking_number,
                executed_version,
                pending_version,
                executed_score,
                pending_score,
                upper_bound,
                suggested_add,
                suggested_shed,
                requested,
                pending,
                committed,
                executed,
                n_requested,
                n_pending,
                upper_bound_k,
                flags,
                service_ns,
                engine_ns,
                windows
            ]
        );
        $m!(
            CoverageWindow,
            "covrank_coverage_window_t",
            [base_version, version, score, row0, col0, rows, cols, value_offset, _pad]
        );
        $m!(
            CoverageHeader,
            "covrank_coverage_header_t",
            [
                epoch,
                version,
                base_version,
                last_sequence,
                score,
                cell_size,
                origin_x,
                origin_y,
                rows,
                cols,
                row0,
                col0,
                win_rows,
                win_cols,
                matrix,
                flags,
                _pad
            ]
        );
        $m!(ProfileKnot, "covrank_profile_knot_t", [distance, quality]);
        $m!(
            InstrumentInfo,
            "covrank_instrument_info_t",
            [
                name,
                mast_height,
                target_height,
                fov_deg,
                min_elevation_deg,
                max_elevation_deg,
                index,
                knot_count,
                flags,
                _pad,
                knots
            ]
        );
        $m!(
            Descriptor,
            "covrank_descriptor_t",
            [
                wire_version,
                instrument_count,
                crate_version,
                epoch,
                controller,
                cell_size,
                origin_x,
                origin_y,
                rows,
                cols,
                top_k,
                max_monitors,
                event_buffer,
                grid_buffer,
                request_buffer,
                answer_buffer,
                ranking_buffer,
                window_cells,
                keyframe_interval_ms,
                height_frame,
                flags,
                instruments
            ]
        );
    };
}

pub(crate) use for_each_wire_type;
