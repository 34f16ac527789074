//! `info` (and `setup`): the adapters found and the one in use.

use anyhow::Result;
use ingrid::gpu::GpuContext;

pub fn info(json: bool) -> Result<()> {
    let ctx = GpuContext::new_installing_driver()?;
    let s = &ctx.summary;
    let adapters = ctx.adapters();
    if json {
        let mut v = serde_json::to_value(s)?;
        v["adapters"] = serde_json::to_value(&adapters)?;
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!("adapters found ({}):", adapters.len());
    for a in &adapters {
        println!(
            "  {} ({}, {}, driver {})",
            a.name, a.backend, a.device_type, a.driver
        );
    }
    println!("in use:");
    println!("adapter:      {}", s.name);
    println!("backend:      {}", s.backend);
    println!("device type:  {}", s.device_type);
    println!("driver:       {} {}", s.driver, s.driver_info);
    println!("float atomics: {:?}", s.float_atomics);
    println!("timestamps:   {}", s.timestamp_queries);
    println!(
        "max storage binding: {} MiB",
        s.max_storage_buffer_binding_size >> 20
    );
    println!("max buffer:   {} MiB", s.max_buffer_size >> 20);
    println!(
        "storage buffers per stage: {}",
        s.max_storage_buffers_per_shader_stage
    );
    println!(
        "workgroup: {} invocations, {} KiB shared, {} groups per dimension",
        s.max_compute_invocations_per_workgroup,
        s.max_compute_workgroup_storage_size >> 10,
        s.max_compute_workgroups_per_dimension
    );
    println!(
        "subgroup size: {}..{}",
        s.min_subgroup_size, s.max_subgroup_size
    );
    println!("features:     {}", s.features.join(", "));
    Ok(())
}
