# Scrapes every graspd replica of the compose deployment (found by DNS: each replica answers to
# the service name, so a scaled-up replica is scraped within refresh_interval), the balancer and
# Prometheus itself.
global:
  scrape_interval: 5s
  evaluation_interval: 15s

scrape_configs:
  - job_name: graspd
    dns_sd_configs:
      - names: [graspd]
        type: A
        port: 9090
        refresh_interval: 5s
  - job_name: balancer
    static_configs:
      - targets: ["balancer:8404"]
  - job_name: prometheus
    static_configs:
      - targets: ["localhost:9090"]
